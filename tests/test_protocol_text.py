"""Issue 26, items 3 and 6: the multi-sensor protocol's layout (a verdict box per sensor under test
on page 1, the sections in a fixed order, no nearly empty page, the overview figure) and one way of
writing text everywhere (grouped counts, °² not deg², the minus sign U+2212, no "run run4", no
"1 epochs", ISO dates instead of POSIX seconds, the window's icons and time axes).

The forbidden forms are looked for in what the user reads: the protocols' text (pypdf), the command
line's output, the window's labels."""

from __future__ import annotations

import contextlib
import io
import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pypdf
import pytest
from test_ui_window import calls, make_window, wait_result  # noqa: F401  (fixtures)

from heading_gui.cli import main
from heading_gui.io.demo import write_demo_trial, write_three_sensor_trial
from heading_gui.io.project import load_project

#: What must never be printed for people, with the reason.
FORBIDDEN = {
    # an ASCII hyphen-minus starting a number (not in a date, a serial number, a range or a name)
    "ASCII minus": re.compile(r"(?<![\w.\-])-\.?\d"),
    "deg² instead of °²": re.compile(r"\bdeg(?:²|\^2|2)"),
    "run run": re.compile(r"\b[Rr]un run"),
    "a plural after 1": re.compile(
        r"(?<![\d.,])\b1 (?:epochs|samples|runs|lines|gaps|values|intervals|lags|replicas|files)\b"
    ),
    # a count of five digits or more without the thousands separator (ISO/IEC 17025 is a name)
    "ungrouped count": re.compile(r"(?<![\w.\-/])(?<!IEC )\d{5,}(?![\w.])"),
    "POSIX seconds": re.compile(r"\b1\d{9}(?:\.\d+)? s\b"),
}


def forbidden_in(text: str) -> list[str]:
    out = []
    for why, pattern in FORBIDDEN.items():
        for m in pattern.finditer(text):
            out.append(f"{why}: …{text[max(0, m.start() - 50) : m.end() + 30]}…")
    return out


def run_cli(args: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(args)
    return code, out.getvalue(), err.getvalue()


def pdf_pages(path: Path) -> list[str]:
    return [" ".join(p.extract_text().split()) for p in pypdf.PdfReader(str(path)).pages]


def body_fill(path: Path) -> list[float]:
    """How far down each page its body text reaches, as a fraction of the body (header and footer
    lines left out): a page whose last line is a tenth of the way down is nearly empty."""
    fills = []
    for page in pypdf.PdfReader(str(path)).pages:
        height = float(page.mediabox.height)
        ys: list[float] = []

        def visit(text: str, cm: Any, tm: Any, _font: Any, _size: Any, ys: list[float] = ys) -> None:
            if text.strip():
                ys.append(float(cm[5]) + float(tm[5]) * float(cm[3]))

        page.extract_text(visitor_text=visit)
        # the body: below the header (top 25 mm) and above the footer (bottom 20 mm)
        top, bottom = height - 25 / 25.4 * 72, 20 / 25.4 * 72
        body = [y for y in ys if bottom < y < top]
        fills.append((top - min(body)) / (top - bottom) if body else 0.0)
    return fills


@pytest.fixture(scope="module")
def three(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    folder = tmp_path_factory.mktemp("three")
    write_three_sensor_trial(folder)
    project_path = folder / "three_sensors.hgtrial"
    code, out, err = run_cli(["analyze", str(project_path), "--json", "-"])
    assert code == 0, err
    pdf = folder / "three.pdf"
    code, stdout, err = run_cli(["report", str(project_path), "-o", str(pdf)])
    assert code == 0, err
    return {
        "project": load_project(project_path),
        "json": json.loads(out),
        "pdf": pdf,
        "pages": pdf_pages(pdf),
        "stdout": stdout,
        "path": project_path,
    }


@pytest.fixture(scope="module")
def single(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    folder = tmp_path_factory.mktemp("single")
    write_demo_trial(folder)
    pdf = folder / "single.pdf"
    code, stdout, err = run_cli(["report", str(folder / "demo.hgtrial"), "-o", str(pdf)])
    assert code == 0, err
    return {"pdf": pdf, "pages": pdf_pages(pdf), "stdout": stdout, "path": folder / "demo.hgtrial"}


# -- item 3: the multi-sensor protocol ---------------------------------------------------------------


def tested(three: dict[str, Any]) -> list[str]:
    return [s.name for s in three["project"].sensors if s.role != "RS"]


def test_page_one_has_a_verdict_box_for_each_sensor_under_test(three: dict[str, Any]) -> None:
    page1 = three["pages"][0]
    sensors = {s["name"]: s for s in three["json"]["sensors"]}
    assert sorted(sensors) == sorted(tested(three))
    for name, s in sensors.items():
        assert f"{name}: overall verdict: {s['verdict'].upper()}" in page1
        verdict_of = {r["name"]: r["verdict"].upper() for r in three["json"]["runs"]}
        assert s["runs"]
        listed = ", ".join(f"{r}: {verdict_of[r]}" for r in s["runs"])
        assert f"Runs: {listed}." in page1  # each box lists its own runs only
    assert "Figure 1. Overview" in page1


def test_sections_follow_in_a_fixed_order(three: dict[str, Any]) -> None:
    text = " ".join(three["pages"])
    names = tested(three)
    order = ["1 Summary", "2 Method and settings", "2.1 Software and reproducibility"]
    for i, name in enumerate(names):
        no = 3 + i
        order += [
            f"{no} Sensor under test {name} — ",
            f"{no}.1 Results of {name}",
            f"{no}.2 Figures of {name}",
            f"{no}.3 Decision rule and risk of {name}",
        ]
    hat = 3 + len(names)
    order += [
        f"{hat} Error σ of each sensor without a perfect reference (N-cornered hat)",
        f"{hat + 1} Signatures",
    ]
    at = []
    for heading in order:
        assert text.count(heading) == 1, heading
        at.append(text.index(heading))
    assert at == sorted(at), [h for h, _ in sorted(zip(order, at, strict=True), key=lambda x: x[1])]
    # a sensor's runs are inside its own section only
    for i, name in enumerate(names):
        start = text.index(f"{3 + i} Sensor under test {name} — ")
        end = text.index(f"{4 + i} ", start + 10) if i + 1 < len(names) else text.index(f"{hat} Error σ")
        part = text[start:end]
        for other in names:
            if other != name:
                assert f"Run {other} " not in part


def test_no_nearly_empty_page_and_the_page_count(three: dict[str, Any], single: dict[str, Any]) -> None:
    for d in (three, single):
        pages = d["pages"]
        assert all(f"of {len(pages)}" in p for p in pages)  # "Page X of N" agrees with the file
        fills = body_fill(d["pdf"])
        # every page but the last is filled at least a third of the way down (the old page 2 of
        # the three-sensor protocol held one verdict box: a tenth)
        assert all(f >= 0.33 for f in fills[:-1]), fills
    # four runs of two sensors and the hat: 19 pages before issue 26, 14 after
    assert len(three["pages"]) <= 15  # 14, and a page for the four runs' noise figures (issue 25)
    assert len(single["pages"]) <= 11  # one sensor, four runs: as before the overview figure


def test_overview_figure_data(three: dict[str, Any]) -> None:
    from heading_gui.report.plots import OVERVIEW_CEILING, SENSOR_COLORS, overview_plot_data
    from heading_gui.trial import analyze_sensors, group_by_sensor, project_hat, with_hat

    project = three["project"]
    runs = []
    for e in project.runs:
        run = project.load_run(e).run
        run.source["sensor_name"] = e.sensor
        runs.append(run)
    analysis = analyze_sensors(group_by_sensor(runs, project.sensors), project.settings)
    hat = project_hat(project, project.settings)
    analysis = with_hat(analysis, hat) if hat is not None else analysis
    d = overview_plot_data([(s.sensor.name, s.result) for s in analysis.sensors])
    assert d is not None and [s.name for s in d.series] == tested(three)
    assert len({s.color for s in d.series}) == len(d.series) and d.series[0].color == SENSOR_COLORS[0]
    by_name = {r["name"]: r for r in three["json"]["runs"]}
    for s in d.series:
        for name, sig, up in zip(s.runs, s.sigma_ts, s.upper, strict=True):
            assert sig == pytest.approx(by_name[name]["sigma_ts"], rel=1e-12)
            expected = by_name[name]["risk"]["sigma_ts_upper"]
            if expected is None:  # no calibrated risk (issue 24): no bound drawn
                assert math.isnan(up)
            else:
                assert up == pytest.approx(expected, rel=1e-12)
    # the axis' top: 3 × the largest estimate or norm unless every bound is lower (then 8 % above it)
    top = max(max(float(np.max(s.sigma_ts)), s.sigma_max) for s in d.series)
    bounds = max(float(np.nanmax(s.upper)) for s in d.series)  # a run without a bound: NaN
    assert d.ceiling == pytest.approx(1.08 * min(bounds, OVERVIEW_CEILING * top))
    beyond = [(n, float(u)) for s in d.series for n, u in zip(s.runs, s.upper, strict=True) if u > d.ceiling]
    # (the demo's HEHDT 2, whose bound was tens of degrees at ν_eff < 1, has no calibrated bound now)
    assert d.beyond() == beyond
    # the caption gives the value of each bound drawn to the edge
    page1 = three["pages"][0]
    for name, u in beyond:
        assert f"{name}: {f'{u:.6g}'}°" in page1


def test_overview_is_vector_and_in_the_single_sensor_protocol_too(single: dict[str, Any]) -> None:
    text = " ".join(single["pages"])
    assert "All runs against the norm" in text and "Overview: the estimate" in text
    for page in pypdf.PdfReader(str(single["pdf"])).pages:
        xobjects = page["/Resources"].get("/XObject") or {}
        assert not [k for k in xobjects if xobjects[k].get_object().get("/Subtype") == "/Image"]


def test_cli_says_each_sensors_verdict(three: dict[str, Any]) -> None:
    verdicts = ", ".join(f"{s['name']} {s['verdict'].upper()}" for s in three["json"]["sensors"])
    assert f"(verdicts {verdicts}, 4 runs)" in three["stdout"]
    assert "verdicts " + verdicts in three["pages"][-1]  # signed: per sensor, never one pooled verdict


# -- item 6: one way of writing text -----------------------------------------------------------------


def test_protocols_have_none_of_the_forbidden_forms(three: dict[str, Any], single: dict[str, Any]) -> None:
    bad = [f"three-sensor p. {i}: {x}" for i, p in enumerate(three["pages"], 1) for x in forbidden_in(p)]
    bad += [f"single p. {i}: {x}" for i, p in enumerate(single["pages"], 1) for x in forbidden_in(p)]
    assert not bad, "\n".join(bad)
    # the negative numbers are there, with the minus sign (run means, limits (7), the hat)
    assert re.search(r"\u22120\.\d", " ".join(three["pages"]))
    assert "\u22120.0491906" in " ".join(single["pages"])  # run1's lower limit (7), "-0.0491906" before


def test_hat_counts_are_grouped_and_in_the_right_number(three: dict[str, Any]) -> None:
    code, out, err = run_cli(["analyze", str(three["path"]), "--hat", "--json", "-"])
    assert code == 0, err
    n = json.loads(out)["hat"]["n"]
    assert n >= 1000
    grouped = f"{n:,}".replace(",", " ")
    text = " ".join(three["pages"])
    assert f"over {grouped} common epochs" in text
    assert f"{n} common epochs" not in text


def test_command_line_output_has_none_of_the_forbidden_forms(
    three: dict[str, Any], single: dict[str, Any]
) -> None:
    texts = [three["stdout"], single["stdout"]]
    for path in (three["path"], single["path"]):
        code, out, err = run_cli(["analyze", str(path), "--verbose"])
        assert code == 0, err
        texts += [out, err]
    code, out, err = run_cli(["analyze", str(three["path"]), "--hat"])
    assert code == 0, err
    texts.append(out)
    bad = [x for t in texts for x in forbidden_in(t)]
    assert not bad, "\n".join(bad)
    assert "\u2212" in texts[2] + texts[4]  # the demo's negative means and limits (7)
    # machine output keeps ASCII: the JSON's numbers
    code, out, _ = run_cli(["analyze", str(single["path"]), "--json", "-"])
    assert "\u2212" not in json.dumps([r["mean"] for r in json.loads(out)["runs"]])


def test_epoch_spans_in_error_messages_are_iso_dates() -> None:
    from heading_gui.io.model import Channel
    from heading_gui.io.pairing import _span_text, iso_utc

    t = np.array([1306933631.0, 1306933632.5, 1306937231.0])
    ch = Channel("GYRO", t, np.zeros(3), time_kind="epoch")
    text = _span_text(ch)
    assert text == "2011-06-01 13:07:11 UTC to 2011-06-01 14:07:11 UTC"
    assert not forbidden_in(text)
    assert iso_utc(1306933632.5) == "2011-06-01 13:07:12.500 UTC"
    rel = Channel("GYRO", np.array([0.0, 3599.0]), np.zeros(2))
    assert _span_text(rel) == "0 s to 3599 s"


def test_minus_signs_and_plural() -> None:
    from heading_gui.analysis.units import minus_signs, plural

    expected = "c = \u22120.049, [\u2212180, 180), 1.9e\u221205"
    assert minus_signs("c = -0.049, [-180, 180), 1.9e-05") == expected
    for keep in ("2024-05-01", "GX1-0042", "HEHDT-INHDT", "100-110 s", "--trim-start 900"):
        assert minus_signs(keep) == keep
    assert plural(1, "epoch") == "1 epoch" and plural(3599, "epoch") == "3\u202f599 epochs"


def test_window_labels_icons_and_time_axes(qtbot, calls, three: dict[str, Any]) -> None:  # noqa: F811
    from PySide6.QtWidgets import QAbstractButton, QLabel, QPlainTextEdit, QTableWidget

    from heading_gui.ui.plots_common import TimeAxisItem

    w = make_window(qtbot)
    w.open_project(str(three["path"]))
    wait_result(qtbot, w)
    qtbot.waitUntil(lambda: not w.busy and not w.timeline.loading, timeout=30_000)
    texts = [x.text() for x in w.findChildren(QLabel) if x.text()]
    texts += [x.text() for x in w.findChildren(QAbstractButton) if x.text()]
    texts += [x.toPlainText() for x in w.findChildren(QPlainTextEdit)]
    for table in w.findChildren(QTableWidget):
        texts += [
            table.item(i, j).text()
            for i in range(table.rowCount())
            for j in range(table.columnCount())
            if table.item(i, j) is not None
        ]
    w.sensor_bar.hat_button.click() if hasattr(w.sensor_bar, "hat_button") else None
    qtbot.waitUntil(lambda: not w.busy, timeout=30_000)
    texts.append(w.sensor_bar.hat_warnings.toPlainText())
    hat = w.sensor_bar.hat_table
    texts += [hat.item(i, j).text() for i in range(hat.rowCount()) for j in range(5) if hat.item(i, j)]
    bad = [x for t in texts for x in forbidden_in(re.sub(r"<[^>]+>", "", t))]
    assert not bad, "\n".join(bad)

    # Export CSV does not wear Save's icon (toolbar and results panel)
    def image(icon: Any) -> Any:
        return icon.pixmap(32, 32).toImage()

    assert image(w.act_csv.icon()) != image(w.act_save.icon())
    assert image(w.results_panel.csv_button.icon()) != image(w.act_save.icon())
    # the Time line and the Headings plot: one time format (h:mm:ss), and the time axis ends at the data
    tl = w.timeline
    hd = w.plot_panel.headings
    assert isinstance(tl.time_axis, TimeAxisItem) and isinstance(hd.time_axis, TimeAxisItem)
    ticks = [0.0, 600.0, 3600.0]
    assert tl.time_axis.tickStrings(ticks, 1.0, 600.0) == hd.time_axis.tickStrings(ticks, 1.0, 600.0)
    assert tl.time_axis.tickStrings(ticks, 1.0, 600.0) == ["00:00:00", "00:10:00", "01:00:00"]
    x_lo, x_hi = tl.plot_item.viewRange()[0]
    assert x_hi == pytest.approx(tl.span[1], abs=1e-6 * max(1.0, tl.span[1]))
    assert math.isfinite(x_lo)


def test_a_window_outside_the_data_names_its_span_from_the_first_common_sample(tmp_path: Path) -> None:
    """The error gives the data's span in the window's origin (seconds from the first common sample,
    as the Time line shows it) and as UTC dates, never as POSIX seconds."""
    write_three_sensor_trial(tmp_path)
    project = load_project(tmp_path / "three_sensors.hgtrial")
    project.runs[0].window = (5000.0, 6000.0)  # the records last 3600 s
    project.save(tmp_path / "outside.hgtrial")
    code, _, err = run_cli(["analyze", str(tmp_path / "outside.hgtrial")])
    assert code == 2 and err.count("\n") == 1, err
    assert "holds no samples" in err and "from the first common sample" in err
    m = re.search(r"the data span (\S+) s to (\S+) s from the first common sample", err)
    assert m and float(m.group(1)) < 1.0 and 3598.0 < float(m.group(2)) < 3600.0
    assert re.search(r"\d{4}-\d\d-\d\d \d\d:\d\d:\d\d(\.\d{3})? UTC to \d{4}-\d\d-\d\d", err)
    assert not forbidden_in(err), err
