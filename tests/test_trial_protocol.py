"""Issue 12, item 3 in the protocol and the window: the three-sensor demo trial gives one part per
sensor under test (its serial number, norm, runs and verdict) and the N-cornered hat section; a
one-sensor trial's protocol is as before; the window still opens the new format and the old one."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import pypdf
import pytest
from test_ui_window import calls, make_window, wait_result  # noqa: F401  (fixtures)

from heading_gui.cli import main
from heading_gui.io.demo import write_three_sensor_trial
from heading_gui.io.project import load_project


def run_cli(args: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(args)
    return code, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def three(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("three")
    write_three_sensor_trial(out)
    return out


def pdf_pages(path: Path) -> list[str]:
    return [" ".join(p.extract_text().split()) for p in pypdf.PdfReader(str(path)).pages]


def test_protocol_has_one_part_per_sensor_and_the_hat(three, tmp_path):
    code, out, err = run_cli(["analyze", str(three / "three_sensors.hgtrial"), "--json", "-"])
    assert code == 0, err
    d = json.loads(out)
    verdicts = {s["name"]: s["verdict"].upper() for s in d["sensors"]}
    pdf = tmp_path / "p.pdf"
    code, out, err = run_cli(["report", str(three / "three_sensors.hgtrial"), "-o", str(pdf)])
    assert code == 0, err
    pages = pdf_pages(pdf)
    text = " ".join(pages)
    part_a = next(i for i, p in enumerate(pages) if "3 Sensor under test HEHDT" in p)
    part_b = next(i for i, p in enumerate(pages) if "4 Sensor under test GPHDT" in p)
    assert part_a < part_b
    assert f"Sensor under test HEHDT — {verdicts['HEHDT']}" in pages[part_a]
    assert "GX1-0042" in pages[part_a] and "Gyrocompass GX-1 (simulated)" in pages[part_a]
    assert "INSB-0002" in pages[part_b] and f"— {verdicts['GPHDT']}" in pages[part_b]
    # each part's runs are its own: the gyro's runs before part B, the INS2's after
    assert "Run HEHDT 2" in " ".join(pages[part_a:part_b]) and "Run GPHDT 1" not in " ".join(
        pages[part_a:part_b]
    )
    assert text.count("Method and settings") == 1  # one common method section
    assert "Verdicts per sensor under test" in pages[0]
    for name, v in verdicts.items():
        assert f"{name}: overall verdict: {v}" in pages[0]  # one verdict box per sensor on page 1
    hat = next(p for p in pages if "N-cornered hat)" in p)
    for name in ("HEHDT", "GPHDT", "INHDT"):
        assert name in hat
    assert "Assumption (c)" in hat
    # independence rejected (INHDT significantly negative): one state for (c), no intervals
    section = " ".join(pages[pages.index(hat) :])
    assert "cannot be checked by the hat" in section and "holds" not in section
    assert "not reliable enough" not in section and "withheld" in section
    assert "cannot be detected from the hat alone" in section
    # the hat names no most-correlated pair of its own: both pairs with INHDT, the README's among them
    assert "with GPHDT's alone" in section and "with HEHDT's alone" in section
    assert "strongest correlation" not in section
    # the per-sensor worst cases are the JSON's
    for s in d["sensors"]:
        assert f"{s['worst']['variance']:.6g}" in text


def test_one_sensor_protocol_has_no_parts(tmp_path):
    from heading_gui.io.demo import write_demo_trial

    write_demo_trial(tmp_path)
    pdf = tmp_path / "p.pdf"
    code, _, err = run_cli(["report", str(tmp_path / "demo.hgtrial"), "-o", str(pdf)])
    assert code == 0, err
    text = " ".join(pdf_pages(pdf))
    assert "Sensor under test" not in text and "N-cornered" not in text and "Overall verdict: BAD" in text


def test_window_opens_the_new_format_and_the_old(qtbot, calls, three, tmp_path):  # noqa: F811
    w = make_window(qtbot)
    w.open_project(str(three / "three_sensors.hgtrial"))
    wait_result(qtbot, w)
    assert not calls.errors
    qtbot.waitUntil(lambda: w.trial_analysis is not None, timeout=30_000)
    assert [r.name for r in w.trial_analysis.runs] == ["HEHDT 1", "HEHDT 2", "GPHDT 1", "GPHDT 2"]
    # the window analyses each run's own window, each sensor on its own (the first one shown)
    p = load_project(three / "three_sensors.hgtrial")
    assert [r.n for r in w.trial_analysis.runs] == [p.load_run(e).run.n_raw for e in p.runs]
    assert [r.name for r in w.result.runs] == ["HEHDT 1", "HEHDT 2"]
    out = tmp_path / "window.png"
    w.grab().save(str(out))
    # saved again from the window it is still format 2 with its sensors and windows
    target = tmp_path / "again.hgtrial"
    w.project.save(target)
    d = json.loads(target.read_text())
    assert d["format_version"] == 2 and [s["name"] for s in d["sensors"]] == ["HEHDT", "GPHDT", "INHDT"]
    assert [r["window"] for r in d["runs"]] == [[0.0, 1800.0], [1800.0, 3600.0]] * 2
    # the bundled demo is a format-1 file: it opens as ever
    from heading_gui.resources import demo_dir

    assert json.loads((demo_dir() / "demo.hgtrial").read_text())["format_version"] == 1
    assert w.open_demo()
    wait_result(qtbot, w, lambda r: len(r.runs) == 4 and r.runs[0].name == "run1")
    assert not calls.errors
