"""A moved trial can be repaired in the window (issue 13, item 4): inputs found beside the project
or its other inputs (same name and SHA-256) are re-linked silently and said so; "Locate all in
folder…" re-links a folder of files at once and says plainly which differ. Verdicts are compared
with analyze_trial on runs the test imports itself from the files on disk."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from dataclasses import replace
from pathlib import Path

import pytest

from heading_gui.analysis import analyze_trial
from heading_gui.io.pairing import load_run
from heading_gui.io.project import load_project
from heading_gui.resources import demo_dir
from heading_gui.ui import dialogs

WAIT_MS = 30_000
NAMES = ["run1", "run2", "run3", "run4"]


@pytest.fixture
def errors(monkeypatch, gui_home) -> list[tuple[str, str]]:
    got: list[tuple[str, str]] = []
    monkeypatch.setattr(dialogs, "show_error", lambda p, t, m, d="": got.append((t, m)))
    monkeypatch.setattr(dialogs, "ask_unsaved", lambda parent, name: "discard")

    def unexpected(*args, **kw):
        raise AssertionError(f"an unexpected question: {args[1:]}")

    for name in (
        "ask_unusable",
        "confirm_changed_input",
        "ask_save_conflict",
        "ask_open_locked",
        "exec_dialog",
    ):
        monkeypatch.setattr(dialogs, name, unexpected)
    monkeypatch.setattr(dialogs, "get_folder", lambda *a, **k: "")
    return got


@pytest.fixture
def window(qtbot, errors):
    from heading_gui.ui.mainwindow import MainWindow

    w = MainWindow(restore_layout=False)
    qtbot.addWidget(w)
    w.resize(1600, 1000)
    w.show()
    return w


def idle(qtbot, w) -> None:
    qtbot.waitUntil(lambda: not w.busy, timeout=WAIT_MS)


def sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def expected(project_path: Path, folder: Path, names: list[str]):
    """The demo's verdict over ``names``, imported here from ``folder`` with the project's options."""
    project = load_project(project_path)
    runs = [
        replace(
            load_run([folder / f"{e.name}.csv"], name=e.name, **e.options).run, excluded=tuple(e.excluded)
        )
        for e in project.runs
        if e.name in names
    ]
    return analyze_trial(runs, project.settings.with_changes(latitude=project.meta.latitude))


def verdicts(trial) -> list[tuple[str, object, int]]:
    return [(r.name, r.verdict, r.n) for r in trial.runs]


def test_a_project_moved_with_its_data_opens_clean(qtbot, window, errors, tmp_path):
    shutil.copytree(demo_dir(), tmp_path / "a" / "trial")
    os.replace(tmp_path / "a", tmp_path / "b")  # the whole trial folder moved
    project = tmp_path / "b" / "trial" / "demo.hgtrial"
    assert window.open_project(project)
    idle(qtbot, window)
    qtbot.waitUntil(lambda: window.result is not None and len(window.result.runs) == 4, timeout=WAIT_MS)
    assert not errors and not window.unusable_runs() and not window.isWindowModified()
    assert [e.files for e in window.project.runs] == [[f"{n}.csv"] for n in NAMES]
    assert verdicts(window.result) == verdicts(expected(project, project.parent, NAMES))


def test_an_input_moved_beside_the_project_is_relinked_silently_and_said_so(qtbot, window, errors, tmp_path):
    folder = tmp_path / "trial"
    shutil.copytree(demo_dir(), folder)
    project = folder / "demo.hgtrial"
    d = json.loads(project.read_text(encoding="utf-8"))
    d["runs"][1]["files"] = ["old-data/run2.csv"]  # the folder it was in is gone; the file is beside
    project.write_text(json.dumps(d), encoding="utf-8")
    assert window.open_project(project)
    idle(qtbot, window)
    qtbot.waitUntil(lambda: window.result is not None and len(window.result.runs) == 4, timeout=WAIT_MS)
    assert not errors and not window.unusable_runs()
    assert window.entry("run2").files == ["run2.csv"]
    assert window.isWindowModified()  # the new path is to be saved
    note = f"run2: found moved file at {folder / 'run2.csv'}"
    assert any(note in n for n in window.relink_log)
    assert note in window.statusBar().currentMessage()
    assert verdicts(window.result) == verdicts(expected(project, folder, NAMES))


def test_a_project_moved_without_its_data_is_repaired_by_locate_all(qtbot, window, errors, tmp_path):
    data = tmp_path / "data"
    shutil.copytree(demo_dir(), data)
    (tmp_path / "new").mkdir()
    project = tmp_path / "new" / "demo.hgtrial"
    os.replace(data / "demo.hgtrial", project)  # copied elsewhere without its run files
    with open(data / "run2.csv", "a", encoding="utf-8") as fh:
        fh.write("3600.00,10.00000,10.00000\n")  # and run2's file has changed since
    recorded = load_project(project).runs[1].sha256[0]
    assert window.open_project(project)
    idle(qtbot, window)
    assert [e.name for e, _ in window.unusable_runs()] == NAMES
    assert len(errors) == 1 and "not found" in errors[0][1] and "Locate all in folder" in errors[0][1]
    assert window.runs_panel.locate_all_button.isVisibleTo(window.runs_panel)
    errors.clear()

    assert window.locate_all_in_folder(data)
    idle(qtbot, window)
    qtbot.waitUntil(lambda: window.result is not None and len(window.result.runs) == 3, timeout=WAIT_MS)
    # Three runs re-linked; run2 is named plainly, with both hashes, and stays unusable.
    assert [e.name for e, _ in window.unusable_runs()] == ["run2"]
    assert len(errors) == 1
    title, text = errors[0]
    assert "not re-linked" in title
    assert "run2: run2.csv in" in text and "contents differ" in text
    assert sha(data / "run2.csv")[:16] in text and recorded[:16] in text
    done, rest = text.split("\n\n", 1)
    assert done.startswith("Re-linked: run1: run1.csv found in") and "run3" in done and "run4" in done
    assert "run2" not in done and not any(n in rest for n in ("run1", "run3", "run4"))
    assert [window.entry(n).files for n in ("run1", "run3", "run4")] == [
        [f"../data/{n}.csv"] for n in ("run1", "run3", "run4")
    ]
    assert window.entry("run2").files == ["run2.csv"] and window.entry("run2").sha256 == [recorded]
    assert verdicts(window.result) == verdicts(expected(project, data, ["run1", "run3", "run4"]))
    assert window.isWindowModified()

    # Save As elsewhere rewrites the relative paths: the saved trial finds its files again.
    target = tmp_path / "other" / "saved.hgtrial"
    target.parent.mkdir()
    assert window.save_as(target)
    saved = load_project(target)
    assert saved.runs[0].files == ["../data/run1.csv"]
    assert saved.resolve(saved.runs[0].files[0]).resolve() == (data / "run1.csv").resolve()


def test_locate_all_with_nothing_missing_says_so(qtbot, window, errors, tmp_path):
    shutil.copytree(demo_dir(), tmp_path / "trial")
    assert window.open_project(tmp_path / "trial" / "demo.hgtrial")
    idle(qtbot, window)
    qtbot.waitUntil(lambda: window.result is not None, timeout=WAIT_MS)
    assert not window.locate_all_in_folder(tmp_path)
    assert "nothing to locate" in window.statusBar().currentMessage()
