"""The protocol's own fields from the command line (`heading-gui report --organisation … --date …`)
and the trial's conditions and basis of σ_ref, which the project stores and the protocol prints."""

from __future__ import annotations

import json
import re
import shutil
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import pypdf
import pytest

from heading_gui.cli import main
from heading_gui.io.demo import write_demo_trial
from heading_gui.io.project import MAX_LINE_CHARS, ProjectError, load_project

FIELDS = {
    "--protocol-number": "HG-2026-042",
    "--operator": "A. Operator",
    "--organisation": "Test House Ltd",
    "--checked-by": "B. Checker",
    "--approved-by": "C. Approver",
    "--remarks": "Run order as planned; no deviations.",
    "--date": "2024-05-03",
    "--conditions": "sea state 3, 12 kn",
    "--sigma-ref-basis": "calibration certificate No. CC-77/2024",
}


def pdf_text(path: Path) -> str:
    return " ".join(re.sub(r"\s+", " ", p.extract_text()) for p in pypdf.PdfReader(path).pages)


def run_cli(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def one_run_trial(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The demo trial with its first run only (the protocol in a few seconds), in its own folder."""
    folder = tmp_path_factory.mktemp("demo")
    write_demo_trial(folder)
    d = json.loads((folder / "demo.hgtrial").read_text(encoding="utf-8"))
    d["runs"] = d["runs"][:1]
    used = d["runs"][0]["source"]
    d["sources"] = [s for s in d["sources"] if s["name"] == used]
    path = folder / "one.hgtrial"
    path.write_text(json.dumps(d), encoding="utf-8")
    return path


@pytest.fixture
def trial(one_run_trial: Path, tmp_path: Path) -> Path:
    dst = tmp_path / "trial"
    shutil.copytree(one_run_trial.parent, dst)
    return dst / one_run_trial.name


def test_report_prints_every_field_given_on_the_command_line(qapp: Any, trial: Path, capsys) -> None:
    before = trial.read_bytes()
    out = trial.parent / "protocol.pdf"
    argv = ["report", str(trial), "-o", str(out)]
    for option, value in FIELDS.items():
        argv += [option, value]
    code, stdout, err = run_cli(argv, capsys)
    assert code == 0, err
    assert f"wrote {out}" in stdout
    text = pdf_text(out)
    for option, value in FIELDS.items():
        assert value in text, f"{option} {value!r} is not in the protocol"
    # Each where it belongs: the conditions in the trial's table, the basis beside σ_ref, the
    # names on the signature lines, the date of issue in the title block and every header.
    assert "Conditions sea state 3, 12 kn" in text
    assert "Basis of σref calibration certificate No. CC-77/2024" in text
    assert "Organisation Test House Ltd" in text and "Date of issue 2024-05-03" in text
    assert "Protocol remarks. Run order as planned; no deviations." in text
    pages = len(pypdf.PdfReader(out).pages)
    assert text.count("Issued 2024-05-03") == pages
    assert text.count("B. Checker") >= 1 and text.count("C. Approver") >= 1
    assert trial.read_bytes() == before  # the project is an input: never written by `report`


def test_report_falls_back_to_the_trials_conditions_and_basis(qapp: Any, trial: Path, capsys) -> None:
    d = json.loads(trial.read_text(encoding="utf-8"))
    d["meta"].update(conditions="sea state 5, 18 kn", sigma_ref_basis="hat of the trial, 2024-05-01")
    trial.write_text(json.dumps(d), encoding="utf-8")
    out = trial.parent / "p.pdf"
    code, _, err = run_cli(["report", str(trial), "-o", str(out)], capsys)
    assert code == 0, err
    text = pdf_text(out)
    assert "Conditions sea state 5, 18 kn" in text and "Basis of σref hat of the trial, 2024-05-01" in text
    # Given on the command line, they win over the project's.
    code, _, err = run_cli(
        ["report", str(trial), "-o", str(out), "--conditions", "calm", "--sigma-ref-basis", "certificate"],
        capsys,
    )
    assert code == 0, err
    text = pdf_text(out)
    assert "Conditions calm" in text and "sea state 5" not in text
    assert "Basis of σref certificate" in text and "hat of the trial" not in text


def test_without_a_basis_no_basis_row_and_conditions_dashed(qapp: Any, trial: Path, capsys) -> None:
    out = trial.parent / "p.pdf"
    code, _, err = run_cli(["report", str(trial), "-o", str(out)], capsys)
    assert code == 0, err
    text = pdf_text(out)
    assert "Conditions —" in text and "Basis of" not in text


@pytest.mark.parametrize(
    "bad", ["2024-13-01", "2024-02-30", "03.05.2024", "2024-5-3", "20240503", "today", ""], ids=repr
)
def test_report_date_must_be_an_iso_date(trial: Path, capsys, bad: str) -> None:
    out = trial.parent / "p.pdf"
    code, stdout, err = run_cli(["report", str(trial), "-o", str(out), "--date", bad], capsys)
    assert code == 2 and stdout == "" and not out.exists()
    assert "argument --date" in err and "YYYY-MM-DD" in err and "Traceback" not in err


@pytest.mark.parametrize("option", ["--organisation", "--checked-by", "--conditions", "--sigma-ref-basis"])
def test_report_one_line_fields_have_the_projects_limit(trial: Path, capsys, option: str) -> None:
    out = trial.parent / "p.pdf"
    code, _, err = run_cli(["report", str(trial), "-o", str(out), option, "x" * (MAX_LINE_CHARS + 1)], capsys)
    assert code == 2 and not out.exists()
    assert f"argument {option}" in err and f"at most {MAX_LINE_CHARS}" in err


# -- the project stores them ------------------------------------------------------------------------


def test_project_round_trips_conditions_and_basis(trial: Path, tmp_path: Path) -> None:
    p = load_project(trial)
    assert (p.meta.conditions, p.meta.sigma_ref_basis) == ("", "")  # a project written before them
    p.meta.conditions = "sea state 3, 12 kn; swell 2 m from 270°"
    p.meta.sigma_ref_basis = "calibration certificate No. CC-77/2024 (σ = 0.02°)"
    saved = p.save(tmp_path / "again.hgtrial")
    raw = json.loads(saved.read_text(encoding="utf-8"))["meta"]
    assert raw["conditions"] == "sea state 3, 12 kn; swell 2 m from 270°"
    assert raw["sigma_ref_basis"] == "calibration certificate No. CC-77/2024 (σ = 0.02°)"
    back = load_project(saved)
    assert back.meta == p.meta


@pytest.mark.parametrize(
    ("key", "value", "problem"),
    [
        ("conditions", 3, "must be"),
        ("sigma_ref_basis", None, "must be"),
        ("conditions", "x" * (MAX_LINE_CHARS + 1), str(MAX_LINE_CHARS)),
        ("sigma_ref_basis", ["calibration"], "must be"),
    ],
    ids=["number", "null", "too_long", "list"],
)
def test_project_refuses_bad_conditions_and_basis(trial: Path, key: str, value: Any, problem: str) -> None:
    d = json.loads(trial.read_text(encoding="utf-8"))
    d["meta"][key] = value
    trial.write_text(json.dumps(d), encoding="utf-8")
    with pytest.raises(ProjectError) as e:
        load_project(trial)
    msg = str(e.value)
    assert str(trial) in msg and f"meta.{key}" in msg and problem in msg, msg


# -- the window's protocol dialog ---------------------------------------------------------------------


def test_protocol_dialog_has_the_two_fields(qtbot) -> None:
    from heading_gui.report.protocol import ProtocolInfo
    from heading_gui.ui import dialogs

    info = ProtocolInfo(conditions="sea state 2", sigma_ref_basis="certificate A")
    dlg = dialogs.ProtocolDialog(None, info)
    qtbot.addWidget(dlg)
    assert dlg.edits["conditions"].text() == "sea state 2"
    assert dlg.edits["sigma_ref_basis"].text() == "certificate A"
    dlg.edits["conditions"].setText("  sea state 4, 10 kn ")
    dlg.edits["sigma_ref_basis"].setText("calibration certificate No. 9")
    assert dlg.info() == replace(
        info, conditions="sea state 4, 10 kn", sigma_ref_basis="calibration certificate No. 9"
    )
    assert dlg.edits["conditions"].maxLength() == MAX_LINE_CHARS


def test_window_saves_the_dialogs_conditions_and_basis_with_the_trial(
    qtbot, gui_home, monkeypatch, trial: Path, tmp_path: Path
) -> None:
    from heading_gui.ui import dialogs, state
    from heading_gui.ui.mainwindow import MainWindow

    answers: list[Any] = []

    def ask_protocol_info(parent, info, page_size="A4", **kw):
        answers.append(info)
        return replace(info, conditions="sea state 3, 12 kn", sigma_ref_basis="certificate No. 5"), "A4"

    monkeypatch.setattr(dialogs, "ask_protocol_info", ask_protocol_info)
    monkeypatch.setattr(dialogs, "get_save_path", lambda *a: str(tmp_path / "out.pdf"))
    monkeypatch.setattr(dialogs, "ask_unsaved", lambda parent, name: "discard")
    w = MainWindow()
    qtbot.addWidget(w)
    w.show()
    assert w.open_project(str(trial))
    qtbot.waitUntil(lambda: not w.busy and w.result is not None, timeout=120_000)
    w.act_pdf.trigger()
    assert answers and answers[0].conditions == "" and answers[0].sigma_ref_basis == ""
    assert (w.project.meta.conditions, w.project.meta.sigma_ref_basis) == (
        "sea state 3, 12 kn",
        "certificate No. 5",
    )
    text = pdf_text(tmp_path / "out.pdf")
    assert "Conditions sea state 3, 12 kn" in text and "Basis of σref certificate No. 5" in text
    # The trial's own, not a preference a next trial would inherit; saved with the trial.
    assert "conditions" not in state.protocol_info() and "sigma_ref_basis" not in state.protocol_info()
    w.project.save(tmp_path / "saved.hgtrial")
    assert asdict(load_project(tmp_path / "saved.hgtrial").meta)["conditions"] == "sea state 3, 12 kn"
    # Undo takes them back, as any change of the trial's metadata.
    w.undo_stack.undo()
    assert (w.project.meta.conditions, w.project.meta.sigma_ref_basis) == ("", "")
