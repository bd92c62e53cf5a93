"""The window's Conformity section (issue 27): IMO A.424(XI) numbers on screen against a hand
computation from the files, the reading instants on the Differences plot, the switch in the
settings panel (stored, undoable), and the main demo (1-hour runs) not applicable, nothing failed."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from PySide6.QtCore import Qt

OUTPUT = Path(__file__).parent / "output"
WAIT_MS = 60_000


def make_window(qtbot, monkeypatch):
    from heading_gui.ui import dialogs
    from heading_gui.ui.mainwindow import MainWindow

    def unexpected(*args, **kw):
        raise AssertionError(f"an unexpected dialog: {args[1:]}")

    for name in ("show_error", "ask_yes_no"):
        monkeypatch.setattr(dialogs, name, unexpected)
    monkeypatch.setattr(dialogs, "ask_unsaved", lambda parent, name: "discard")  # at the window's close
    w = MainWindow()
    qtbot.addWidget(w)
    w.resize(1600, 1000)
    w.show()
    return w


def wait_result(qtbot, w, check=None) -> None:
    qtbot.waitUntil(
        lambda: not w.busy and w.result is not None and (check is None or bool(check(w.result))),
        timeout=WAIT_MS,
    )


def _hand(path: Path, trim: float, lat: float) -> tuple[float, float, list[float]]:
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    kept = data[data[:, 0] >= data[0, 0] + trim]
    times, x = [], []
    for k in range(10):
        i = int(np.argmin(np.abs(kept[:, 0] - (kept[0, 0] + 1200 * k))))
        d = kept[i, 1] - kept[i, 2]
        d = d - 360 if d >= 180 else d + 360 if d < -180 else d
        times.append(kept[i, 0] - data[0, 0])
        x.append(d)
    spe = sum(x) / 10
    return spe, math.sqrt(sum((v - spe) ** 2 for v in x) / 10), times


def _num(text: str) -> float:
    return float(text.replace("\u2212", "-").replace("\u202f", ""))


@pytest.fixture
def imo_window(qtbot, monkeypatch, tmp_path):
    from heading_gui.io.demo_imo import write_imo_trial

    files = write_imo_trial(tmp_path / "imo")
    w = make_window(qtbot, monkeypatch)
    assert w.open_project(tmp_path / "imo" / "imo_a424.hgtrial")
    wait_result(qtbot, w, lambda r: r.imo_a424 is not None)
    return w, files


def test_the_section_shows_the_hand_computed_numbers_and_the_plot_marks_the_readings(qtbot, imo_window):
    w, files = imo_window
    panel = w.conformity_panel
    rows = panel.rows()
    assert [r[0] for r in rows] == ["runup1", "runup2", "runup3"]
    assert panel.table.horizontalHeaderItem(1).text() == "Settle point error [°]"
    spes = []
    for row, path in zip(rows, files, strict=True):
        spe, rms, _ = _hand(path, 1800.0, 59.9)
        spes.append(spe)
        # four significant digits on screen
        assert _num(row[1]) == pytest.approx(spe, rel=5e-4)
        assert _num(row[2]) == pytest.approx(rms, rel=5e-4)
        assert row[4] == "✓ pass"
    sec = 1 / math.cos(math.radians(59.9))
    assert rows[0][3] == f"±{0.75 * sec:.4g} / < {0.25 * sec:.4g}"
    rep = panel.repeatability_label.text()
    assert f"{max(spes) - min(spes):.4g}°" in rep and "✓ pass" in rep
    assert "Conforms." in panel.result_label.text()
    assert "σ_ref = 0.04°" in panel.caveat_label.text() and "conservative" in panel.caveat_label.text()

    w.runs_panel.select("runup2")
    qtbot.waitUntil(lambda: w._shown_run == "runup2", timeout=WAIT_MS)
    marks = w.plot_panel.differences.imo_marks
    x, y = marks.getData()
    _, _, times = _hand(files[1], 1800.0, 59.9)
    np.testing.assert_allclose(x, times, atol=1e-9)
    rr = w.result.run("runup2")
    imo = w.result.imo_a424.run("runup2")
    np.testing.assert_allclose(y, rr.series.x[list(imo.indices)], atol=0)
    OUTPUT.mkdir(exist_ok=True)
    w.conformity_dock.raise_()
    qtbot.waitUntil(lambda: panel.isVisible(), timeout=WAIT_MS)
    panel.grab().save(str(OUTPUT / "conformity_section.png"))
    w.plot_panel.differences.grab().save(str(OUTPUT / "conformity_differences.png"))


def test_the_switch_is_stored_undone_and_needs_a_latitude(qtbot, imo_window, tmp_path):
    from heading_gui.io.project import load_project

    w, _ = imo_window
    sp = w.settings_panel
    assert sp.imo_a424.isChecked()
    sp.imo_a424.setChecked(False)
    wait_result(qtbot, w, lambda r: r.imo_a424 is None)
    assert "is off" in w.conformity_panel.result_label.text()
    assert "IMO A.424(XI) conformity" in w.undo_stack.undoText()
    w.undo_stack.undo()
    wait_result(qtbot, w, lambda r: r.imo_a424 is not None)
    assert sp.imo_a424.isChecked()
    # the latitude emptied: the switch cannot hold without it, said at the latitude field
    sp.latitude.clear()
    assert sp.error is not None and sp.error.field == "latitude"
    assert "latitude" in sp.status.text().lower()
    sp.latitude.setText("59.9")
    assert sp.error is None
    # stored in the project
    target = tmp_path / "saved.hgtrial"
    assert w.save_as(target)
    saved = load_project(target).settings
    assert saved.imo_a424 is True and saved.latitude == 59.9


def test_the_main_demo_is_not_applicable_and_nothing_fails(qtbot, monkeypatch):
    w = make_window(qtbot, monkeypatch)
    assert w.open_demo()
    wait_result(qtbot, w)
    verdicts = [r.verdict for r in w.result.runs]
    assert w.result.imo_a424 is None and "is off" in w.conformity_panel.result_label.text()
    w.settings_panel.imo_a424.setChecked(True)  # the demo's latitude 59.9° is in its metadata
    wait_result(qtbot, w, lambda r: r.imo_a424 is not None)
    rows = w.conformity_panel.rows()
    assert len(rows) == 4
    for row in rows:
        assert row[1].startswith("not applicable: needs 3 h after the trim")
    text = w.conformity_panel.result_label.text()
    assert text.startswith("IMO A.424(XI): not applicable: needs 3 h after the trim")
    assert "FAIL" not in text and "Does not conform" not in text
    assert [r.verdict for r in w.result.runs] == verdicts  # the paper's verdicts stay
    w.runs_panel.select("run1")
    qtbot.waitUntil(lambda: w._shown_run == "run1", timeout=WAIT_MS)
    assert w.plot_panel.differences.imo_marks.getData()[0].size == 0
    w.conformity_dock.raise_()
    qtbot.waitUntil(lambda: w.conformity_panel.isVisible(), timeout=WAIT_MS)
    OUTPUT.mkdir(exist_ok=True)
    w.conformity_panel.grab().save(str(OUTPUT / "conformity_demo.png"))
    assert w.conformity_dock.toggleViewAction().text() == "Conformity"
    assert Qt.DockWidgetArea.BottomDockWidgetArea == w.dockWidgetArea(w.conformity_dock)


def _pdf_text(pdf: Path) -> str:
    import re

    import pypdf

    return re.sub(r"\s+", " ", " ".join(p.extract_text() for p in pypdf.PdfReader(pdf).pages))


def test_the_protocol_has_the_section_with_the_readings_limits_and_caveat(tmp_path):
    from heading_gui.analysis.method import fmt
    from heading_gui.cli import main
    from heading_gui.io.demo_imo import write_imo_trial

    files = write_imo_trial(tmp_path / "imo")
    pdf = tmp_path / "imo.pdf"
    assert main(["report", str(tmp_path / "imo" / "imo_a424.hgtrial"), "-o", str(pdf)]) == 0
    text = _pdf_text(pdf)
    assert "7.1 IMO A.424(XI) conformity" in text
    assert "59.9° (sec φ = 1.99398)" in text
    for path in files:
        data = np.loadtxt(path, delimiter=",", skiprows=1)
        kept = data[data[:, 0] >= 1800.0]
        for k in (0, 4, 9):
            i = int(np.argmin(np.abs(kept[:, 0] - (kept[0, 0] + 1200 * k))))
            d = kept[i, 1] - kept[i, 2]
            assert fmt(d, 4) in text  # the reading as the readings table prints it
        spe, rms, _ = _hand(path, 1800.0, 59.9)
        assert f"{fmt(spe, 6)}°" in text and f"{fmt(rms, 6)}°" in text
    assert "Conforms." in text and "FAIL" not in text
    assert "(σref = 0.04°)" in text.replace("σ ref", "σref") and "conservative" in text


def test_the_protocol_of_the_main_demo_says_not_applicable(tmp_path):
    from heading_gui.cli import main
    from heading_gui.io.demo import write_demo_trial

    write_demo_trial(tmp_path)
    pdf = tmp_path / "demo.pdf"
    assert main(["report", str(tmp_path / "demo.hgtrial"), "-o", str(pdf), "--imo-a424"]) == 0
    text = _pdf_text(pdf)
    assert "7.1 IMO A.424(XI) conformity" in text
    assert text.count("not applicable: needs 3 h after the trim") >= 4
    assert "FAIL" not in text and "Does not conform" not in text
    # beyond 70°: every run-up of the IMO trial not applicable, no limits stated
    from heading_gui.io.demo_imo import write_imo_trial

    write_imo_trial(tmp_path / "imo")
    pdf75 = tmp_path / "imo75.pdf"
    assert (
        main(["report", str(tmp_path / "imo" / "imo_a424.hgtrial"), "-o", str(pdf75), "--latitude", "75"])
        == 0
    )
    text = _pdf_text(pdf75)
    assert "none at φ = 75°" in text and text.count("75° is beyond ±70°") >= 3
