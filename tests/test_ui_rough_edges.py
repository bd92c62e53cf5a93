"""The smaller rough edges of issue 13 (item 6): the plots' labels and legends inside their
widgets and off the data, the M = 1 dead zone, settings problems named by their labels."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PySide6 import QtWidgets

from heading_gui.analysis.method import analyze_trial
from heading_gui.analysis.settings import Settings
from heading_gui.analysis.simulate import DEMO_SETTINGS as DEMO
from heading_gui.analysis.simulate import demo_runs
from heading_gui.ui.panels import dead_zone_text, field_label
from heading_gui.ui.plots import DifferencePlot, OverviewPlot

DEMO_SETTINGS = Settings.from_dict(DEMO)


@pytest.fixture(scope="module")
def trial():
    return analyze_trial(demo_runs(scale=0.5), DEMO_SETTINGS)


def show(qtbot, widget, size):
    qtbot.addWidget(widget)
    widget.resize(*size)
    widget.show()
    qtbot.waitExposed(widget)
    QtWidgets.QApplication.processEvents()
    return widget


@pytest.mark.parametrize("size", [(1150, 480), (750, 260)])
def test_band_labels_sit_inside_the_view_right_of_the_data(qtbot, trial, size):
    w = show(qtbot, DifferencePlot(), size)
    r = trial.runs[1]
    w.set_result(r, DEMO_SETTINGS)
    QtWidgets.QApplication.processEvents()
    vb = w.plot_item.vb
    view = vb.sceneBoundingRect()
    t_end = float(r.series.t[-1])
    for ln in w._band_lines():
        box = ln.label.sceneBoundingRect()
        assert view.contains(box), (ln.label.format, box, view)  # never cut off by the view's edge
        left = vb.mapSceneToView(box.topLeft()).x()
        assert left > t_end, ln.label.format  # never on the data: right of the last sample
    # Zoomed or panned by the user, the view is the user's: no refit on a resize.
    vb.setXRange(100.0, 200.0, padding=0.0)
    vb.sigRangeChangedManually.emit([True, True])
    w.resize(size[0] - 50, size[1])
    QtWidgets.QApplication.processEvents()
    assert vb.viewRange()[0] == pytest.approx([100.0, 200.0])


@pytest.mark.parametrize("size", [(1150, 480), (760, 420)])
def test_overview_legend_is_never_clipped(qtbot, trial, size):
    w = show(qtbot, OverviewPlot(), size)
    w.set_trial(trial)
    QtWidgets.QApplication.processEvents()
    scene = w.plot_widget.sceneRect()
    legend = w.legend.sceneBoundingRect()
    assert legend.right() <= scene.right() + 0.5 and legend.bottom() <= scene.bottom() + 0.5
    # The lower allowed limit's label is inside the view, not cut by its bottom edge.
    assert w.plot_item.vb.sceneBoundingRect().contains(w.k_sigma_lower.label.sceneBoundingRect())


def test_dead_zone_with_m_1_is_said_to_be_none():
    r = analyze_trial(demo_runs(scale=0.5)[:1], DEMO_SETTINGS.with_changes(m=1.0)).runs[0]
    c5 = r.criterion5
    assert c5.limit_good == pytest.approx(c5.limit_bad)  # the paper's (5) with M = 1
    text = dead_zone_text(c5.limit_good, c5.limit_bad, 1.0, "deg")
    assert text.startswith("No dead zone in (5): M = 1") and "UNDECIDED" not in text
    r7 = analyze_trial(demo_runs(scale=0.5)[:1], DEMO_SETTINGS).runs[0].criterion5
    assert "UNDECIDED" in dead_zone_text(r7.limit_good, r7.limit_bad, 0.7, "deg")
    sigma_max, sigma_ref_max, m = (
        DEMO_SETTINGS.norms.sigma_max,
        DEMO_SETTINGS.norms.sigma_ref_max,
        DEMO_SETTINGS.m,
    )
    # Independently: (5)'s limits are σ_max² + M²σ_ref,max² and σ_max² + σ_ref,max².
    assert r7.limit_good == pytest.approx(sigma_max**2 + m**2 * sigma_ref_max**2)
    assert r7.limit_bad == pytest.approx(sigma_max**2 + sigma_ref_max**2)
    assert np.isfinite(r7.limit_good)


def test_settings_problems_are_named_by_their_labels():
    assert field_label("sigma_max") == "σ_max" and field_label("norms.sigma_ref_max") == "σ_ref,max"
    assert field_label("trim_start") == "Stabilization trim"


def test_sigma_ts_zero_is_explained_in_the_table_and_the_warnings(qtbot, trial):
    from heading_gui.ui.panels import SIGMA_TS_ZERO_TIP, ResultsPanel

    runs = demo_runs(scale=0.5)
    # A known σ_ref of the RS larger than the scatter of the differences: σ̂_TS = √max(D̃x − σ_ref², 0) = 0.
    s = DEMO_SETTINGS.with_changes(sigma_ref=1.0)
    got = analyze_trial(runs, s)
    assert all(r.variance < 1.0 for r in got.runs)
    assert all(r.sigma_ts == 0.0 and r.confidence_limits.low == r.confidence_limits.up for r in got.runs)
    assert [r.verdict for r in got.runs] == [r.verdict for r in trial.runs]  # σ_ref decides nothing
    for r in got.runs:
        (w,) = [w for w in r.warnings if w.startswith("σ̂_TS = 0")]
        assert "limits (7) reduce to the bias c" in w
    panel = ResultsPanel()
    qtbot.addWidget(panel)
    panel.set_result(got)
    from heading_gui.analysis.table import KEYS

    col = KEYS.index("sigma_ts")
    assert panel.table.rowCount() == len(got.runs) + 1
    for i in range(len(got.runs)):
        assert panel.table.item(i, col).toolTip() == SIGMA_TS_ZERO_TIP
        assert panel.table.item(i, KEYS.index("limit_low")).toolTip() == SIGMA_TS_ZERO_TIP
    panel.set_result(trial)  # σ̂_TS > 0: no such note
    assert all(panel.table.item(i, col).toolTip() != SIGMA_TS_ZERO_TIP for i in range(len(trial.runs)))


def test_the_import_report_says_what_became_of_the_lines_not_used():
    from heading_gui.io.pairing import load_run
    from heading_gui.ui.dialogs import report_html

    log = Path(__file__).parents[2] / "shared" / "data" / "real" / "rst39.log"
    if not log.is_file():
        pytest.skip("the shared real logs are not here")
    lr = load_run([log])
    text = report_html(lr.report, lr.alignment)
    # Counted independently from the file: GGA, RMC and ZDA sentences carry no heading.
    lines = log.read_bytes().splitlines()
    others = {
        k: sum(1 for ln in lines if ln.startswith(f"${k},".encode())) for k in ("GPGGA", "GPRMC", "GPZDA")
    }
    assert others == {"GPGGA": 40, "GPRMC": 4, "GPZDA": 4}
    assert "158 lines read, 104 used; 48 hold no heading (other sentences, not needed: GPGGA 40" in text
    assert "<td>GPHDT</td>" in text and "<td>TS</td>" in text and "<td>RS</td>" in text


def test_data_folder_is_the_one_the_readme_names_and_old_data_move_up(monkeypatch, tmp_path):
    from heading_gui.ui import state

    share = tmp_path / "share"
    doubled = share / "heading-gui" / "heading-gui"  # what QStandardPaths gives for org = app = heading-gui
    (doubled / "demo").mkdir(parents=True)
    (doubled / "crash.log").write_text("old crash\n", encoding="utf-8")
    (doubled / "demo" / "run1.csv").write_text("t,ts,rs\n", encoding="utf-8")
    monkeypatch.setattr(state.QStandardPaths, "writableLocation", lambda loc: str(doubled))
    monkeypatch.delenv("HEADING_GUI_DATA_DIR", raising=False)
    state.set_data_dir(None)
    folder = state.data_dir()
    assert folder == share / "heading-gui"
    assert (folder / "crash.log").read_text(encoding="utf-8") == "old crash\n"
    assert (folder / "demo" / "run1.csv").is_file() and not doubled.exists()
    assert state.crash_log_path() == folder / "crash.log"
    readme = (Path(__file__).parents[1] / "README.md").read_text(encoding="utf-8")
    assert "`~/.local/share/heading-gui/`" in readme
    # The doubled folder is named only as where earlier builds kept the data.
    assert readme.count(".local/share/heading-gui/heading-gui") == 1 and "moved up" in readme


def test_a_name_already_in_the_new_folder_is_never_overwritten(monkeypatch, tmp_path):
    from heading_gui.ui import state

    doubled = tmp_path / "heading-gui" / "heading-gui"
    doubled.mkdir(parents=True)
    (doubled / "crash.log").write_text("old\n", encoding="utf-8")
    (tmp_path / "heading-gui" / "crash.log").write_text("new\n", encoding="utf-8")
    monkeypatch.setattr(state.QStandardPaths, "writableLocation", lambda loc: str(doubled))
    monkeypatch.delenv("HEADING_GUI_DATA_DIR", raising=False)
    state.set_data_dir(None)
    assert state.data_dir() == tmp_path / "heading-gui"
    assert (tmp_path / "heading-gui" / "crash.log").read_text(encoding="utf-8") == "new\n"
    assert (doubled / "crash.log").read_text(encoding="utf-8") == "old\n"  # kept, not lost


def test_file_dialogs_start_in_the_last_folder_chosen(monkeypatch, tmp_path):
    from heading_gui.ui import dialogs, state

    asked: list[str] = []
    (tmp_path / "logs").mkdir()
    chosen = tmp_path / "logs" / "run1.csv"

    def fake_open(parent, caption, start, filters):
        asked.append(start)
        return [str(chosen)], ""

    monkeypatch.setattr(dialogs.QFileDialog, "getOpenFileNames", staticmethod(fake_open))
    assert state.last_folder() is None
    dialogs.get_open_paths(None, "Add run files", "")
    assert asked == [""]  # nothing remembered yet: Qt's default
    assert state.last_folder() == tmp_path / "logs"
    dialogs.get_open_paths(None, "Add run files", "")
    assert asked[-1] == str(tmp_path / "logs")
    dialogs.get_open_paths(None, "Add run files", str(tmp_path))  # a folder asked for wins
    assert asked[-1] == str(tmp_path)


def test_the_bundle_readme_names_only_what_the_bundle_holds():
    root = Path(__file__).parents[1]
    text = (root / "installer" / "README-linux.txt").read_text(encoding="utf-8")
    build = (root / "installer" / "build_linux.sh").read_text(encoding="utf-8")
    assert "README.md in this folder" in text and "README of the project" not in text
    assert 'cp README.md "$bundle/README.md"' in build
    assert "~/.local/share/heading-gui/" in text


def test_the_invalid_settings_banner_and_the_m_1_text_in_the_window(qtbot, monkeypatch):
    from heading_gui.ui import dialogs
    from heading_gui.ui.mainwindow import MainWindow

    monkeypatch.setattr(dialogs, "show_error", lambda *a, **k: None)
    monkeypatch.setattr(dialogs, "ask_unsaved", lambda parent, name: "discard")
    w = MainWindow(restore_layout=False)
    qtbot.addWidget(w)
    w.show()
    assert w.open_demo()
    qtbot.waitUntil(lambda: not w.busy and w.result is not None, timeout=30_000)
    sp = w.settings_panel
    sp.m.setText("1")
    sp._changed()
    qtbot.waitUntil(
        lambda: not w.busy and w.result is not None and w.result.settings.m == 1.0, timeout=30_000
    )
    c5 = w.result.runs[0].criterion5
    assert sp.dead_zone.text().startswith("No dead zone in (5): M = 1")
    assert "UNDECIDED" not in sp.dead_zone.text() and c5.limit_good == pytest.approx(c5.limit_bad)
    sp.sigma_max.setText("-1")
    sp._changed()
    banner = w.results_panel.stale_label.text()
    assert banner.startswith("⚠ σ_max: ") and "sigma_max" not in banner
    w.dirty = False


def test_protocol_explains_sigma_ts_zero_in_the_worst_case_section(qapp, tmp_path):
    import re

    import pypdf

    from heading_gui.io.project import load_project
    from heading_gui.report.protocol import ProtocolInfo, write_protocol_pdf
    from heading_gui.resources import demo_dir

    project = load_project(demo_dir() / "demo.hgtrial")
    runs = [lr.run for lr in project.load_runs()]
    out = tmp_path / "p.pdf"
    zero = project.settings.with_changes(sigma_ref=1.0)
    trial = analyze_trial(runs, zero)
    assert all(r.sigma_ts == 0.0 for r in trial.runs)
    write_protocol_pdf(out, trial, project, ProtocolInfo(protocol_number="T-13"))
    pages = pypdf.PdfReader(out).pages
    # section 7 (the worst case) may begin on the page before the signatures
    last = re.sub(r"\s+", " ", " ".join(p.extract_text() for p in pages[-2:]))
    assert "= 0 (run1, run2, run3, run4)" in last and "reduce to the bias c" in last
    normal = tmp_path / "n.pdf"
    write_protocol_pdf(
        normal, analyze_trial(runs, project.settings), project, ProtocolInfo(protocol_number="T-13")
    )
    assert "reduce to the bias" not in " ".join(p.extract_text() for p in pypdf.PdfReader(normal).pages)
