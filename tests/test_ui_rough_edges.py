"""The smaller rough edges of issue 13 (item 6): the plots' labels and legends inside their
widgets and off the data, the M = 1 dead zone, settings problems named by their labels."""

from __future__ import annotations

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
