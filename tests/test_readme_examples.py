"""Every `heading-gui analyze|plan|report` example of the README runs as written.

Each one is taken from the README itself (its fenced code blocks, and the code spans of its tables),
run in a fresh copy of the folder `heading-gui demo-data` writes (the working directory, as the
README says), and must exit 0. Where the README states a verdict in the example's comment
("run1 GOOD, …: overall BAD"), that verdict is checked against the analysis; the plan's
"Reachable: about 2.2 h" against the plan; and every file an example names as its output exists.
"""

from __future__ import annotations

import json
import re
import shlex
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from heading_gui import cli
from heading_gui.io.demo import THREE_SENSOR_FOLDER

README = Path(__file__).resolve().parents[1] / "README.md"
SUBCOMMANDS = ("analyze", "plan", "report")
VERDICTS = ("GOOD", "UNDECIDED", "BAD")


@dataclass(frozen=True)
class Example:
    line: int  # in the README, 1-based
    argv: tuple[str, ...]  # after "heading-gui"
    comment: str

    @property
    def id(self) -> str:
        return f"L{self.line}-{self.argv[0]}"


def _split_comment(text: str) -> tuple[str, str]:
    """The command and its trailing '# comment' (a '#' inside quotes is part of the command)."""
    quote = ""
    for i, ch in enumerate(text):
        if quote:
            quote = "" if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch == "#" and (i == 0 or text[i - 1].isspace()):
            return text[:i].rstrip(), text[i + 1 :].strip()
    return text.rstrip(), ""


def _example(line: int, text: str) -> Example | None:
    command, comment = _split_comment(text.strip())
    if not command.startswith("heading-gui "):
        return None
    argv = shlex.split(command)[1:]
    if not argv or argv[0] not in SUBCOMMANDS:
        return None
    return Example(line, tuple(argv), comment)


def readme_examples(text: str) -> list[Example]:
    """The examples of fenced code blocks (a trailing backslash continues a line) and of table cells."""
    found: list[Example] = []
    fenced = False
    pending: tuple[int, str] | None = None
    for number, raw in enumerate(text.splitlines(), start=1):
        if raw.lstrip().startswith("```"):
            fenced = not fenced
            pending = None
            continue
        if fenced:
            start, body = pending if pending is not None else (number, "")
            body += raw.strip()
            if body.endswith("\\"):
                pending = (start, body[:-1] + " ")
                continue
            pending = None
            ex = _example(start, body)
            if ex is not None:
                found.append(ex)
        elif raw.lstrip().startswith("|"):
            for span in re.findall(r"`([^`]+)`", raw):
                ex = _example(number, span)
                if ex is not None:
                    found.append(ex)
    return found


EXAMPLES = readme_examples(README.read_text(encoding="utf-8"))


def test_the_readme_has_the_examples_this_test_runs() -> None:
    """The extraction itself: it finds every kind, so a changed README cannot leave this test empty."""
    kinds = {ex.argv[0] for ex in EXAMPLES}
    assert kinds == set(SUBCOMMANDS), kinds
    assert len(EXAMPLES) >= 15
    assert sum(bool(stated_verdicts(ex.comment)) for ex in EXAMPLES) >= 5
    assert any("--split" in ex.argv for ex in EXAMPLES) and any("--windows" in ex.argv for ex in EXAMPLES)
    assert any("--hat" in ex.argv for ex in EXAMPLES)
    # the parser on a made-up README: continued lines, comments, quotes, table cells, other commands
    sample = (
        "```\nheading-gui analyze a.csv \\\n  --m 0.7   # run1 GOOD: overall GOOD\nheading-gui --demo\n"
        'heading-gui report t.hgtrial -o "p #1.pdf"\n```\n| x | `heading-gui plan --rate 10` |\n'
        "`heading-gui analyze not-in-a-table.csv`\n"
    )
    got = readme_examples(sample)
    assert [(e.line, e.argv, e.comment) for e in got] == [
        (2, ("analyze", "a.csv", "--m", "0.7"), "run1 GOOD: overall GOOD"),
        (5, ("report", "t.hgtrial", "-o", "p #1.pdf"), ""),
        (7, ("plan", "--rate", "10"), ""),
    ]


def stated_verdicts(comment: str) -> dict[str, str]:
    """{"run1": "GOOD", "overall": "BAD", …} from a comment such as "run1 GOOD, run3 BAD: overall BAD"."""
    return {
        name.rstrip(":,"): verdict
        for name, verdict in re.findall(r"([\w.\-/]+):? (" + "|".join(VERDICTS) + r")\b", comment)
    }


def analysis_verdicts(blob: dict[str, Any]) -> dict[str, str]:
    """The verdicts of the JSON of `analyze` by name: "overall", each sensor's, each run's."""
    out = {"overall": str(blob["verdict"]).upper()}
    out.update({s["name"]: str(s["verdict"]).upper() for s in blob["sensors"]})
    out.update({r["name"]: str(r["verdict"]).upper() for r in blob["runs"]})
    return out


@pytest.fixture(scope="session")
def pristine_demo(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """What `heading-gui demo-data DIR` writes, once; every example gets a copy of its own."""
    folder = tmp_path_factory.mktemp("demo-data") / "demo"
    assert cli.main(["demo-data", str(folder)]) == 0
    assert {p.name for p in folder.iterdir()} >= {"demo.hgtrial", "run1.csv", "run4.csv", THREE_SENSOR_FOLDER}
    return folder


def _outputs(argv: tuple[str, ...]) -> list[str]:
    """The files an example says it writes (`--json F`, `--table F`, `-o F`), not stdout."""
    names = [argv[i + 1] for i, a in enumerate(argv[:-1]) if a in ("--json", "--table", "-o", "--output")]
    return [n for n in names if n != "-"]


@pytest.mark.parametrize("example", EXAMPLES, ids=[ex.id for ex in EXAMPLES])
def test_readme_example_runs_as_written(
    example: Example, pristine_demo: Path, tmp_path: Path, monkeypatch, capsys, qapp
) -> None:
    folder = tmp_path / "demo"
    shutil.copytree(pristine_demo, folder)
    monkeypatch.chdir(folder)
    analyses: list[Any] = []
    original = cli.format_analysis

    def capture(analysis: Any) -> str:  # the analysis the text output prints
        analyses.append(analysis)
        return original(analysis)

    monkeypatch.setattr(cli, "format_analysis", capture)
    code = cli.main(list(example.argv))
    out, err = capsys.readouterr()
    where = f"README line {example.line}: heading-gui {shlex.join(example.argv)}"
    assert code == 0, f"{where}\nexit {code}: {err}"
    for name in _outputs(example.argv):
        assert (folder / name).is_file() and (folder / name).stat().st_size > 0, f"{where}: no {name}"
    json_to_stdout = "--json" in example.argv and example.argv[example.argv.index("--json") + 1] == "-"
    blob = json.loads(out) if json_to_stdout else None

    stated = stated_verdicts(example.comment)
    if stated:
        assert example.argv[0] == "analyze", where
        if blob is None:
            assert len(analyses) == 1, where
            blob = analyses[0].to_dict()
        got = analysis_verdicts(blob)
        assert {k: got.get(k) for k in stated} == stated, where
    if example.argv[0] == "plan" and example.comment.startswith("Reachable"):
        _check_plan(example, out, blob, where)


def _check_plan(example: Example, out: str, blob: dict[str, Any] | None, where: str) -> None:
    practical = not example.comment.startswith("Reachable but impractical")
    if blob is None:
        head = "Reachable. " if practical else "Reachable but impractical. "
        assert out.startswith(head), f"{where}: {out[:80]!r}"
        found = re.search(r"A run of ([\d.]+) h", out)
        assert found is not None, where
        hours = float(found.group(1))
    else:
        assert blob["reachable"] is True and blob["practical"] is practical, where
        hours = blob["duration_s"] / 3600
    said_h = re.search(r"about ([\d.]+) h", example.comment)
    said_days = re.search(r"(\d+) days", example.comment)
    if said_h:
        assert abs(hours - float(said_h.group(1))) <= 0.05 * hours, f"{where}: {hours:.2f} h"
    if said_days:
        assert round(hours / 24) == int(said_days.group(1)), f"{where}: {hours / 24:.1f} days"
