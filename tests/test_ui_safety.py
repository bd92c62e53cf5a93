"""Nothing leaves a verdict unannounced, and two windows never silently undo each other (issue 15).

A run whose input changed or vanished stays in the trial, marked; the protocol is refused until
the user re-links it or leaves it out with a reason, and then says so on page 1. The verdicts
checked here are computed independently with analyze_trial on runs the test loads itself.

Two windows on one project: the lock beside the project file, the save conflict (the file changed
on disk since it was read), per-window recovery files and the autosave ceiling.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import pypdf
import pytest
from PySide6.QtCore import Qt, QTimer

from heading_gui.analysis import analyze_trial
from heading_gui.io.project import load_project
from heading_gui.resources import demo_dir
from heading_gui.ui import dialogs, state

OUTPUT = Path(__file__).parent / "output"
WAIT_MS = 30_000
CHANGED_LINE = "3600.00,10.00000,10.00000\n"  # appended to a demo run: its SHA-256 no longer matches


@dataclass
class Answers:
    """What the patched dialogs were asked, and what they answer."""

    errors: list[tuple[str, str, str]] = field(default_factory=list)
    unusable: list[dict[str, str]] = field(default_factory=list)
    unusable_answer: str = "cancel"
    reasons: list[dict[str, str]] = field(default_factory=list)
    reason_answer: str | None = None
    open_path: str = ""
    open_path_asked: list[str] = field(default_factory=list)
    confirm: list[str] = field(default_factory=list)
    confirm_answer: bool = False
    conflicts: list[tuple[str, str]] = field(default_factory=list)
    conflict_answer: str = "cancel"
    locked: list[tuple[str, str]] = field(default_factory=list)
    locked_answer: str = "cancel"
    protocols: list[dict[str, Any]] = field(default_factory=list)
    save_path: str = ""
    yes_no: list[str] = field(default_factory=list)
    yes_no_answer: bool = False


@pytest.fixture
def answers(monkeypatch, gui_home) -> Answers:
    a = Answers()

    def ask_unusable(parent, title, text, informative, run):
        a.unusable.append({"title": title, "text": text, "informative": informative, "run": run})
        return a.unusable_answer

    def ask_leave_out_reason(parent, run, default, problem=""):
        a.reasons.append({"run": run, "default": default, "problem": problem})
        return a.reason_answer

    def get_open_path(parent, caption, suggested, filters):
        a.open_path_asked.append(caption)
        return a.open_path

    def confirm_changed_input(parent, run, text):
        a.confirm.append(text)
        return a.confirm_answer

    def ask_save_conflict(parent, name, what):
        a.conflicts.append((name, what))
        return a.conflict_answer

    def ask_open_locked(parent, name, where):
        a.locked.append((name, where))
        return a.locked_answer

    def ask_protocol_info(parent, info, page_size="A4", **kw):
        a.protocols.append(kw)
        return replace(info, protocol_number="S-15"), "A4"

    def ask_yes_no(parent, title, text):
        a.yes_no.append(text)
        return a.yes_no_answer

    monkeypatch.setattr(dialogs, "show_error", lambda p, t, m, d="": a.errors.append((t, m, d)))
    monkeypatch.setattr(dialogs, "ask_unusable", ask_unusable)
    monkeypatch.setattr(dialogs, "ask_leave_out_reason", ask_leave_out_reason)
    monkeypatch.setattr(dialogs, "get_open_path", get_open_path)
    monkeypatch.setattr(dialogs, "confirm_changed_input", confirm_changed_input)
    monkeypatch.setattr(dialogs, "ask_save_conflict", ask_save_conflict)
    monkeypatch.setattr(dialogs, "ask_open_locked", ask_open_locked)
    monkeypatch.setattr(dialogs, "ask_protocol_info", ask_protocol_info)
    monkeypatch.setattr(dialogs, "get_save_path", lambda *args, **kw: a.save_path)
    monkeypatch.setattr(dialogs, "ask_yes_no", ask_yes_no)
    monkeypatch.setattr(dialogs, "ask_unsaved", lambda parent, name: "discard")

    def no_dialog(dialog):
        raise AssertionError("a dialog was executed that the test did not expect")

    monkeypatch.setattr(dialogs, "exec_dialog", no_dialog)
    return a


def make_window(qtbot, register: bool = True):
    from heading_gui.ui.mainwindow import MainWindow

    w = MainWindow(restore_layout=False)
    if register:
        qtbot.addWidget(w)
    w.resize(1600, 1000)
    w.show()
    return w


def idle(qtbot, w) -> None:
    qtbot.waitUntil(lambda: not w.busy, timeout=WAIT_MS)


def trial_folder(tmp_path: Path) -> Path:
    folder = tmp_path / "trial"
    shutil.copytree(demo_dir(), folder)
    return folder


def change(path: Path) -> None:
    with open(path, "a", encoding="utf-8") as fh:
        fh.write(CHANGED_LINE)


def pdf_pages(path: Path) -> list[str]:
    return [re.sub(r"\s+", " ", p.extract_text()) for p in pypdf.PdfReader(path).pages]


def expected_trial(project_path: Path, names: list[str], replace_files: dict[str, Path] | None = None):
    """The verdict over the named runs, imported here from the files on disk (the demo's options)."""
    from heading_gui.io.pairing import load_run

    project = load_project(project_path)
    runs = []
    for e in project.runs:
        if e.name not in names:
            continue
        files = [replace_files[e.name]] if replace_files and e.name in replace_files else None
        files = files or [project.resolve(f) for f in e.files]
        runs.append(replace(load_run(files, name=e.name, **e.options).run, excluded=tuple(e.excluded)))
    return analyze_trial(runs, project.settings.with_changes(latitude=project.meta.latitude))


def render_page1(pdf: Path, stem: str) -> None:
    """Page 1 as PNG for a human look (poppler's pdftoppm, when installed); not an assertion."""
    exe = shutil.which("pdftoppm")
    if exe is None:
        return
    OUTPUT.mkdir(exist_ok=True)
    subprocess.run(
        [exe, "-r", "90", "-png", "-f", "1", "-l", "1", str(pdf), str(OUTPUT / stem)], check=True, timeout=120
    )


# -- a run that cannot be used -------------------------------------------------------------------------


def test_changed_input_blocks_the_protocol_until_left_out_with_a_reason(qtbot, answers, tmp_path):
    folder = trial_folder(tmp_path)
    change(folder / "run2.csv")
    # The demo's verdict is BAD because of run3; without run3 and run2 it would be run1's alone. The
    # point is the count: what the protocol must say is over which runs the worst case was taken.
    w = make_window(qtbot)
    assert w.open_project(folder / "demo.hgtrial")
    idle(qtbot, w)
    assert [r.name for r in w.result.runs] == ["run1", "run3", "run4"]
    row = {r.name: r for r in w.runs_panel.rows()}["run2"]
    assert row.unusable and "changed since it was added" in row.problem
    assert w.runs_panel.table.item(1, 5).text() == "⚠ unusable"
    assert w.runs_panel.problem_box.isVisibleTo(w.runs_panel)
    assert (
        "run2" in w.runs_panel.problem_label.text() and "cannot be used" in w.runs_panel.problem_label.text()
    )
    assert "run2" in w.act_pdf.toolTip()
    assert "covers 3 of 4 runs (run2 cannot be used)" in w.results_dock.windowTitle()

    # File → Export protocol PDF… and Print… are refused, naming the run and the two ways out.
    answers.save_path = str(tmp_path / "refused.pdf")
    assert w.export_protocol() is None
    assert w.print_protocol() is False
    assert len(answers.unusable) == 2 and not answers.protocols
    asked = answers.unusable[0]
    assert (
        asked["run"] == "run2" and "run2" in asked["text"] and "changed since it was added" in asked["text"]
    )
    assert "re-link" in asked["informative"] and "leave it out" in asked["informative"]
    assert not (tmp_path / "refused.pdf").exists()

    # "Leave out of the trial…" (the panel's button): the reason is asked, prefilled from the problem.
    answers.reason_answer = None  # cancelled: nothing changes
    w.runs_panel.leave_out_button.click()
    assert w.entry("run2").include and answers.reasons[-1]["run"] == "run2"
    assert answers.reasons[-1]["default"] == "its input file changed after it was added to the trial"
    assert "changed since it was added" in answers.reasons[-1]["problem"]
    answers.reason_answer = "  RS log   edited after the trial  "
    w.runs_panel.leave_out_button.click()
    e = w.entry("run2")
    assert not e.include and e.left_out_reason == "RS log edited after the trial"
    assert w.isWindowModified() and not w.runs_panel.problem_box.isVisibleTo(w.runs_panel)
    assert w.runs_panel.table.item(1, 5).text() == "left out"
    assert "RS log edited after the trial" in w.runs_panel.table.item(1, 5).toolTip()
    assert "covers 3 of 4 runs (run2 left out by the user)" in w.results_dock.windowTitle()

    out = w.export_protocol(tmp_path / "protocol.pdf")
    assert out is not None and out.is_file(), answers.errors
    assert "covers 3 of 4 runs" in answers.protocols[-1]["summary"]
    pages = pdf_pages(out)
    expected = expected_trial(folder / "demo.hgtrial", ["run1", "run3", "run4"])
    assert f"Overall verdict: {expected.verdict.label}" in pages[0]
    assert "The trial's verdict covers 3 of 4 runs." in pages[0]
    assert "Left out by the user: run2 (reason: RS log edited after the trial)." in pages[0]
    assert "Runs 3 of 4 (1 left out by the user" in pages[0]
    assert not any(re.search(r"3\.\d+ run2 — ", p) for p in pages)  # no section for a run not analysed
    assert "3 of 4 runs analysed (1 left out by the user: run2)" in pages[-1]
    render_page1(out, "protocol-left-out")

    # Saved with the reason; the project file says it, and a reload shows it again.
    answers.save_path = str(tmp_path / "saved.hgtrial")
    assert w.save_as(tmp_path / "saved.hgtrial")
    data = json.loads((tmp_path / "saved.hgtrial").read_text(encoding="utf-8"))
    run2 = next(r for r in data["runs"] if r["name"] == "run2")
    assert run2["include"] is False and run2["left_out_reason"] == "RS log edited after the trial"
    assert load_project(tmp_path / "saved.hgtrial").runs[1].left_out_reason == "RS log edited after the trial"


def test_relink_to_the_same_bytes_is_silent(qtbot, answers, tmp_path):
    folder = trial_folder(tmp_path)
    moved = folder / "moved"
    moved.mkdir()
    os.replace(folder / "run2.csv", moved / "run2.csv")
    w = make_window(qtbot)
    assert w.open_project(folder / "demo.hgtrial")
    idle(qtbot, w)
    assert {r.name: r for r in w.runs_panel.rows()}["run2"].unusable
    assert "not found" in {r.name: r for r in w.runs_panel.rows()}["run2"].problem
    before = list(w.entry("run2").sha256)
    assert len(answers.errors) == 1 and "not found" in answers.errors[0][1]  # said at the opening
    answers.errors.clear()

    # The refusal's "Locate…" answer runs the same action as the panel.
    answers.unusable_answer = "locate"
    answers.open_path = str(moved / "run2.csv")
    assert w.export_protocol(tmp_path / "p.pdf") is None
    assert answers.open_path_asked and "run2" in answers.open_path_asked[0]
    idle(qtbot, w)
    qtbot.waitUntil(lambda: w.result is not None and len(w.result.runs) == 4, timeout=WAIT_MS)
    assert not answers.confirm and not answers.errors  # same SHA-256: no question
    e = w.entry("run2")
    assert e.files == ["moved/run2.csv"] and e.sha256 == before
    assert not w.unusable_runs() and not w.runs_panel.problem_box.isVisibleTo(w.runs_panel)
    expected = expected_trial(
        folder / "demo.hgtrial", ["run1", "run2", "run3", "run4"], {"run2": moved / "run2.csv"}
    )
    assert [(r.name, r.verdict, r.n) for r in w.result.runs] == [
        (r.name, r.verdict, r.n) for r in expected.runs
    ]
    assert w.isWindowModified()  # the path changed: to be saved
    out = w.export_protocol(tmp_path / "p.pdf")
    assert out is not None and "covers" not in pdf_pages(out)[0]


def test_relink_to_a_changed_file_asks_first(qtbot, answers, tmp_path):
    folder = trial_folder(tmp_path)
    change(folder / "run2.csv")
    w = make_window(qtbot)
    assert w.open_project(folder / "demo.hgtrial")
    idle(qtbot, w)
    old = list(w.entry("run2").sha256)
    new = hashlib.sha256((folder / "run2.csv").read_bytes()).hexdigest()
    assert new != old[0]

    answers.confirm_answer = False
    assert w.locate_input("run2", [folder / "run2.csv"])
    idle(qtbot, w)
    assert len(answers.confirm) == 1 and "run2.csv" in answers.confirm[0] and new[:16] in answers.confirm[0]
    assert w.entry("run2").sha256 == old and w.unusable_runs()  # declined: still unusable
    assert [r.name for r in w.result.runs] == ["run1", "run3", "run4"]

    answers.confirm_answer = True
    assert w.locate_input("run2", [folder / "run2.csv"])
    idle(qtbot, w)
    qtbot.waitUntil(lambda: len(w.result.runs) == 4, timeout=WAIT_MS)
    assert len(answers.confirm) == 2
    assert w.entry("run2").sha256 == [new] and not w.unusable_runs() and w.isWindowModified()
    expected = expected_trial(folder / "demo.hgtrial", ["run1", "run2", "run3"])
    got = w.result.run("run2")
    assert got.n == expected.run("run2").n and got.variance == pytest.approx(expected.run("run2").variance)
    # The changed file's hash is the one the protocol prints for run2.
    out = w.export_protocol(tmp_path / "p.pdf")
    assert out is not None
    assert new in " ".join(pdf_pages(out))


def test_unticking_use_asks_for_a_reason(qtbot, answers):
    w = make_window(qtbot)
    assert w.open_demo()
    qtbot.waitUntil(lambda: not w.busy and w.result is not None, timeout=WAIT_MS)
    use = w.runs_panel.table.item(0, 0)
    answers.reason_answer = None
    use.setCheckState(Qt.CheckState.Unchecked)  # as a click on the box does
    assert answers.reasons[-1] == {"run": "run1", "default": "not part of this evaluation", "problem": ""}
    assert w.entry("run1").include  # cancelled: still in, the box ticked again
    assert w.runs_panel.table.item(0, 0).checkState() == Qt.CheckState.Checked
    answers.reason_answer = "calibration run before the trial"
    w.runs_panel.table.item(0, 0).setCheckState(Qt.CheckState.Unchecked)
    assert (
        not w.entry("run1").include and w.entry("run1").left_out_reason == "calibration run before the trial"
    )
    qtbot.waitUntil(
        lambda: not w.busy and [r.name for r in w.result.runs] == ["run2", "run3", "run4"], timeout=WAIT_MS
    )
    # Ticked again: back in, the reason gone.
    w.runs_panel.table.item(0, 0).setCheckState(Qt.CheckState.Checked)
    assert w.entry("run1").include and w.entry("run1").left_out_reason == ""
    qtbot.waitUntil(lambda: not w.busy and len(w.result.runs) == 4, timeout=WAIT_MS)


def test_screenshot_with_an_unusable_run(qtbot, answers, tmp_path):
    folder = trial_folder(tmp_path)
    change(folder / "run2.csv")
    w = make_window(qtbot)
    assert w.open_project(folder / "demo.hgtrial")
    idle(qtbot, w)
    w.runs_panel.select("run2")
    qtbot.wait(100)
    OUTPUT.mkdir(exist_ok=True)
    assert w.grab().save(str(OUTPUT / "unusable_run.png"))


# -- two windows on one project ----------------------------------------------------------------------


def test_second_window_is_told_and_a_save_conflict_is_caught(qtbot, answers, tmp_path):
    folder = trial_folder(tmp_path)
    project = folder / "demo.hgtrial"
    a = make_window(qtbot)
    assert a.open_project(project)
    idle(qtbot, a)
    assert not answers.locked
    assert state.lock_path(project).is_file()

    b = make_window(qtbot)
    answers.locked_answer = "cancel"
    assert not b.open_project(project)
    assert answers.locked[-1][0] == "demo.hgtrial" and f"process {os.getpid()}" in answers.locked[-1][1]
    answers.locked_answer = "read_only"
    assert b.open_project(project)
    idle(qtbot, b)
    assert b.read_only and "(read-only)" in b.windowTitle()
    b.project.meta.title = "B's title"
    b._mark_dirty()
    answers.save_path = ""  # Save asks for another name; cancelled
    assert not b.save()
    assert json.loads(project.read_text(encoding="utf-8"))["meta"]["title"] != "B's title"

    answers.locked_answer = "anyway"
    assert b.open_project(project)
    idle(qtbot, b)
    assert not b.read_only
    b.project.meta.title = "B's title"
    b._mark_dirty()
    assert b.save()  # the file is as B read it: no question
    assert not answers.conflicts
    assert json.loads(project.read_text(encoding="utf-8"))["meta"]["title"] == "B's title"

    # A saves over a file B changed since A read it: asked, never silently overwritten.
    a.project.meta.place = "A's place"
    a._mark_dirty()
    answers.conflict_answer = "cancel"
    assert not a.save()
    assert answers.conflicts == [("demo.hgtrial", "was changed on disk")]
    assert json.loads(project.read_text(encoding="utf-8"))["meta"]["title"] == "B's title"
    answers.conflict_answer = "reload"
    assert a.save() is True
    idle(qtbot, a)
    assert a.project.meta.title == "B's title" and a.project.meta.place != "A's place"
    assert not a.isWindowModified()
    assert len(answers.locked) == 3  # A reloaded under its own lock: not asked
    # Now A holds what is on disk: its next save goes through, and B's next one is asked.
    a.project.meta.place = "A's place"
    a._mark_dirty()
    assert a.save() and len(answers.conflicts) == 2  # (the cancelled and the reloading save)
    b.project.meta.remarks = "B again"
    b._mark_dirty()
    answers.conflict_answer = "overwrite"
    assert b.save()
    assert len(answers.conflicts) == 3
    assert json.loads(project.read_text(encoding="utf-8"))["meta"]["remarks"] == "B again"

    # A file deleted meanwhile is a conflict too.
    project.unlink()
    answers.conflict_answer = "cancel"
    a._mark_dirty()
    assert not a.save() and answers.conflicts[-1] == ("demo.hgtrial", "was deleted or moved")

    # A clean close releases the lock: the next window is not asked.
    a.close()
    b.close()
    assert not state.lock_path(project).exists()
    shutil.copyfile(demo_dir() / "demo.hgtrial", project)
    c = make_window(qtbot)
    assert c.open_project(project) and len(answers.locked) == 3
    idle(qtbot, c)


def test_a_stale_lock_of_a_dead_process_is_taken_over(qtbot, answers, tmp_path):
    folder = trial_folder(tmp_path)
    project = folder / "demo.hgtrial"
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True
    )
    pid = int(dead.stdout)
    from PySide6.QtCore import QSysInfo

    state.lock_path(project).write_text(f"{pid}\npython3\n{QSysInfo.machineHostName()}\n", encoding="utf-8")
    w = make_window(qtbot)
    assert w.open_project(project)
    assert not answers.locked
    assert state.lock_path(project).read_text(encoding="utf-8").split("\n")[0] == str(os.getpid())
    idle(qtbot, w)


def _other_windows_save(project: Path, title: str, save: Any = None) -> bytes:
    """Another window's save of the project (the same call, through the save lock): its bytes."""
    other = load_project(project)
    other.meta.title = title
    (save or type(other).save)(other, project)
    return project.read_bytes()


def test_the_window_keeps_the_hash_of_the_bytes_it_wrote(qtbot, answers, tmp_path, monkeypatch):
    """Another window's save landing just after this one's rename is a conflict at the next Save:
    the window remembers what it wrote, never what a read of the file finds afterwards."""
    from heading_gui.io.project import Project

    folder = trial_folder(tmp_path)
    project = folder / "demo.hgtrial"
    a = make_window(qtbot)
    assert a.open_project(project)
    idle(qtbot, a)
    real_save = Project.save
    wrote: list[bytes] = []

    def save_then_another_window_saves(self, path=None, **kw):
        out = real_save(self, path, **kw)
        wrote.append(Path(out).read_bytes())
        _other_windows_save(Path(out), "B's title", real_save)
        return out

    monkeypatch.setattr(Project, "save", save_then_another_window_saves)
    a.project.meta.title = "A's title"
    a._mark_dirty()
    assert a.save()
    monkeypatch.setattr(Project, "save", real_save)
    assert json.loads(wrote[0])["meta"]["title"] == "A's title"
    assert a._identity.sha256 == hashlib.sha256(wrote[0]).hexdigest()
    b_bytes = project.read_bytes()
    assert json.loads(b_bytes)["meta"]["title"] == "B's title"
    a.project.meta.place = "A's place"
    a._mark_dirty()
    answers.conflict_answer = "cancel"
    assert not a.save()
    assert answers.conflicts == [("demo.hgtrial", "was changed on disk")]
    assert project.read_bytes() == b_bytes


def test_a_save_between_the_check_and_the_rename_is_asked(qtbot, answers, tmp_path, monkeypatch):
    """The window's own look at the file finds it unchanged, then another window saves: the
    replacement, checked again under the save lock, is refused and the user is asked."""
    folder = trial_folder(tmp_path)
    project = folder / "demo.hgtrial"
    a = make_window(qtbot)
    assert a.open_project(project)
    idle(qtbot, a)
    others: list[bytes] = []

    def unchanged_then_another_window_saves(path):
        others.append(_other_windows_save(project, f"B's title {len(others)}"))
        return ""

    monkeypatch.setattr(a, "_changed_on_disk", unchanged_then_another_window_saves)
    a.project.meta.title = "A's title"
    a._mark_dirty()
    answers.conflict_answer = "cancel"
    assert not a.save()
    assert answers.conflicts == [("demo.hgtrial", "was changed on disk")]
    assert project.read_bytes() == others[0] and a.isWindowModified()
    answers.conflict_answer = "overwrite"  # asked again (another save came), and the user says so
    assert a.save()
    assert len(answers.conflicts) == 2 and len(others) == 2
    assert json.loads(project.read_text(encoding="utf-8"))["meta"]["title"] == "A's title"
    assert a._identity.sha256 == hashlib.sha256(project.read_bytes()).hexdigest()
    assert not [p.name for p in folder.iterdir() if p.name.endswith((".tmp", ".saving"))]


def test_save_as_and_exports_never_replace_an_input(qtbot, answers, tmp_path):
    folder = trial_folder(tmp_path)
    project = folder / "demo.hgtrial"
    os.link(folder / "run1.csv", tmp_path / "alias.hgtrial")  # run1.csv by another name
    w = make_window(qtbot)
    assert w.open_project(project)
    idle(qtbot, w)
    qtbot.waitUntil(lambda: w.result is not None, timeout=WAIT_MS)
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    alias = tmp_path / "alias.hgtrial"
    assert not w.save_as(alias)
    assert w.export_csv(folder / "run2.csv") is None
    assert w.export_xlsx(project) is None
    assert w.save_png(folder / "." / "run3.csv") is None
    assert w.export_protocol(folder / "run4.csv") is None
    titles = [t for t, _, _ in answers.errors]
    assert titles == [
        "Cannot save the trial",
        "Cannot write the CSV file",
        "Cannot write the Excel workbook file",
        "Cannot write the picture",
        "Cannot write the protocol",
    ]
    for (_, msg, _), name in zip(
        answers.errors, [alias, "run2.csv", project, "run3.csv", "run4.csv"], strict=True
    ):
        assert "refusing to overwrite" in msg and str(
            name if isinstance(name, Path) else folder / name
        ) in msg.replace("/./", "/"), msg
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == before
    assert alias.read_bytes() == before["run1.csv"]
    assert w.project.path == project  # the trial is still that file


# -- recovery files and autosave --------------------------------------------------------------------


def test_recovery_of_a_killed_window_survives_another_windows_clean_exit(qtbot, answers, tmp_path):
    a = make_window(qtbot, register=False)  # "killed" below: never closed
    assert a.open_demo()
    qtbot.waitUntil(lambda: not a.busy and a.result is not None, timeout=WAIT_MS)
    a.project.meta.title = "A's trial"
    a._mark_dirty()
    rec_a = state.recovery_path(a.window_id)
    qtbot.waitUntil(rec_a.is_file, timeout=WAIT_MS)

    b = make_window(qtbot)
    b.project.meta.title = "B's trial"
    b._mark_dirty()
    rec_b = state.recovery_path(b.window_id)
    qtbot.waitUntil(rec_b.is_file, timeout=WAIT_MS)
    assert rec_a != rec_b
    # B saves and exits cleanly: only its own recovery file goes.
    assert b.save_as(tmp_path / "b.hgtrial")
    assert not rec_b.exists() and rec_a.is_file()
    b.project.meta.remarks = "more"
    b._mark_dirty()
    qtbot.waitUntil(rec_b.is_file, timeout=WAIT_MS)
    b.close()
    assert not rec_b.exists() and rec_a.is_file()
    # While A runs, its recovery file is not offered to a new window.
    c = make_window(qtbot)
    assert not c.offer_recovery() and not answers.yes_no

    a.hide()
    a.deleteLater()  # the "kill": no closeEvent, nothing cleaned up
    qtbot.wait(50)
    assert rec_a.is_file()
    answers.yes_no_answer = True
    assert c.offer_recovery()
    assert len(answers.yes_no) == 1
    assert c.project.meta.title == "A's trial" and c.isWindowModified()
    assert not rec_a.exists() and state.recovery_path(c.window_id).is_file()
    idle(qtbot, c)


def test_recoveries_of_other_processes_are_offered_only_when_they_are_dead(gui_home, tmp_path):
    from heading_gui.io.project import Project, TrialMeta

    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True
    )
    alive = os.getppid()  # the process that started this test run: running
    for pid, title in ((int(dead.stdout), "dead"), (alive, "alive")):
        path = state.write_recovery(Project(meta=TrialMeta(title=title)), f"w{pid}")
        blob = json.loads(path.read_text(encoding="utf-8"))
        blob["pid"] = pid
        path.write_text(json.dumps(blob), encoding="utf-8")
    found = state.orphaned_recoveries()
    assert [r.project.meta.title for r in found] == ["dead"]


def test_autosave_fires_within_2_s_under_a_steady_stream_of_edits(qtbot, answers):
    # The brief's numbers, not the module's constants: a change of those must fail here.
    AUTOSAVE_DELAY_MS, AUTOSAVE_MAX_DELAY_MS = 300, 2000

    w = make_window(qtbot)
    rec = state.recovery_path(w.window_id)
    edits: list[float] = []

    def edit() -> None:
        # A latitude typed into the settings panel: a real edit of the trial (no runs: no analysis).
        w.settings_panel.latitude.setText(f"{50 + 0.001 * len(edits):.3f}")
        edits.append(time.monotonic())

    timer = QTimer()
    timer.setInterval(100)  # well under the 300 ms debounce: a plain debounce would never fire
    timer.timeout.connect(edit)
    timer.start()
    try:
        qtbot.waitUntil(lambda: bool(edits), timeout=WAIT_MS)
        qtbot.waitUntil(rec.is_file, timeout=AUTOSAVE_MAX_DELAY_MS + 1500)
        written = time.monotonic()
        assert timer.isActive() and edits[-1] > written - 0.2  # the stream was still going
        assert written - edits[0] <= AUTOSAVE_MAX_DELAY_MS / 1000 + 0.5
        assert written - edits[0] >= AUTOSAVE_DELAY_MS / 1000  # debounced, not written at each edit
        first = json.loads(rec.read_text(encoding="utf-8"))["project"]["meta"]["latitude"]
        assert first is not None and 50 <= first < 50 + 0.001 * len(edits)
        # And again within the ceiling while the edits go on.
        qtbot.waitUntil(
            lambda: json.loads(rec.read_text(encoding="utf-8"))["project"]["meta"]["latitude"] != first,
            timeout=AUTOSAVE_MAX_DELAY_MS + 1500,
        )
        assert timer.isActive()
    finally:
        timer.stop()
