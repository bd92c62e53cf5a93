"""The test protocol (PDF): content traceable to the results, pagination, atomic writing, the CLI.

The demo trial's protocol is written once per module; its text is extracted with pypdf and checked
against the result objects. Its pages are also rendered to PNG in tests/output/report/ (when
pdftoppm is installed) for a human to look at.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

import pypdf
import pytest

from heading_gui.analysis import analyze_trial
from heading_gui.analysis.method import fmt
from heading_gui.analysis.results import Verdict
from heading_gui.analysis.settings import Settings
from heading_gui.analysis.simulate import DEMO_SETTINGS, RunSpec, simulate_run
from heading_gui.io.project import Project, TrialMeta, load_project
from heading_gui.report.content import DIGITS
from heading_gui.report.protocol import (
    ProtocolInfo,
    ReportError,
    print_protocol,
    setup_printer,
    write_protocol_pdf,
)
from heading_gui.resources import demo_dir

OUTPUT = Path(__file__).parent / "output" / "report"
INFO = ProtocolInfo(
    protocol_number="HG-TEST-0042",
    operator="A. Tester",
    checked_by="B. Checker",
    remarks="Protocol written by the test suite.",
)


# -- helpers -----------------------------------------------------------------------------------------


def num(v: float) -> str:
    """The protocol's table format: fmt() at DIGITS significant digits, minus sign U+2212."""
    return fmt(float(v), DIGITS).replace("-", "\u2212")


def parse(text: str) -> float:
    """A printed number back to a float (the protocol's minus sign is U+2212)."""
    return float(text.replace("\u2212", "-"))


def run_head(name: str) -> str:
    """A run at the head of a line: "Run 2", but "run3" (never "Run run3")."""
    return name if name.lower().startswith("run") else f"Run {name}"


def run_ref(name: str) -> str:
    """A run in a sentence: "run 2", but "run3" (never "run run3")."""
    return name if name.lower().startswith("run") else f"run {name}"


def count(n: int) -> str:
    """A count as the protocol prints it, read back by squash(): thousands apart ("27 000")."""
    return f"{n:,}".replace(",", " ")


def squash(text: str) -> str:
    """pypdf separates words by tabs and cells by spaces or newlines; compare on single spaces."""
    return re.sub(r"\s+", " ", text)


def page_texts(pdf: Path) -> list[str]:
    return [squash(p.extract_text()) for p in pypdf.PdfReader(pdf).pages]


def within_printed_precision(parsed: float, value: float, digits: int = DIGITS) -> bool:
    if value == 0:
        return parsed == 0
    half_ulp = 0.5 * 10 ** (math.floor(math.log10(abs(value))) - digits + 1)
    return abs(parsed - value) <= half_ulp * (1 + 1e-9)


def demo_trial_runs(project: Project) -> list[Any]:
    """The demo runs, read from the demo trial's CSV files through the loader."""
    return [lr.run for lr in project.load_runs()]


def render_pngs(pdf: Path, stem: str) -> None:
    """Pages as PNG for a human look (not an assertion), with HEADING_GUI_TEST_PICTURES=1 (they cost
    seconds a protocol, and no test reads them); needs poppler's pdftoppm."""
    exe = shutil.which("pdftoppm")
    if exe is None or os.environ.get("HEADING_GUI_TEST_PICTURES") != "1":
        return
    OUTPUT.mkdir(parents=True, exist_ok=True)
    for old in OUTPUT.glob(f"{stem}-*.png"):
        old.unlink()
    subprocess.run([exe, "-r", "110", "-png", str(pdf), str(OUTPUT / stem)], check=True, timeout=120)


# -- fixtures ----------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def demo(qapp: Any, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    project = load_project(demo_dir() / "demo.hgtrial")
    trial = analyze_trial(demo_trial_runs(project), project.settings)
    out = tmp_path_factory.mktemp("protocol") / "demo protocol.pdf"
    write_protocol_pdf(out, trial, project, INFO)
    OUTPUT.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(out, OUTPUT / "demo.pdf")
    render_pngs(out, "demo")
    texts = page_texts(out)
    return {"project": project, "trial": trial, "pdf": out, "texts": texts, "all": " ".join(texts)}


@pytest.fixture()
def demo_copy(tmp_path: Path) -> Path:
    """The demo trial folder copied, so that refusals to overwrite inputs never risk the repository."""
    dst = tmp_path / "trial"
    shutil.copytree(demo_dir(), dst)
    return dst / "demo.hgtrial"


def run_section(demo: dict[str, Any], name: str) -> str:
    """The text of the pages of one run's section (it starts on a new page)."""
    texts = demo["texts"]
    start = next(i for i, t in enumerate(texts) if re.search(rf"3\.\d+ {re.escape(run_head(name))} — ", t))
    end = next(
        (
            i
            for i in range(start + 1, len(texts))
            if re.search(r"3\.\d+ (Run )?\S+ — |4 Assumption checks", texts[i])
        ),
        len(texts),
    )
    return " ".join(texts[start:end])


# -- content -----------------------------------------------------------------------------------------


def test_every_page_has_header_and_page_x_of_y(demo: dict[str, Any]) -> None:
    texts = demo["texts"]
    n = len(texts)
    assert n >= 5  # title + method, one page per run, the trial's results
    title = demo["project"].meta.title
    for i, t in enumerate(texts, start=1):
        assert f"Page {i} of {n}" in t, f"page {i}"
        assert "Test protocol No. HG-TEST-0042" in t
        assert title in t
        others = [m for m in re.findall(r"Page (\d+) of (\d+)", t) if m != (str(i), str(n))]
        assert not others, f"page {i} carries another page number {others}"


def test_title_block(demo: dict[str, Any]) -> None:
    first = demo["texts"][0]
    meta = demo["project"].meta
    for field in (
        meta.title,
        meta.ship,
        meta.ts_type,
        meta.ts_serial,
        meta.rs_type,
        meta.rs_serial,
        meta.place,
        meta.date_start,
        meta.organisation,
        "A. Tester",
        "HG-TEST-0042",
    ):
        assert field in first, field
    assert f"{meta.latitude:g}°" in first
    assert re.search(r"Date of issue \d{4}-\d\d-\d\d", first)


def test_method_and_settings(demo: dict[str, Any]) -> None:
    trial = demo["trial"]
    s = trial.settings
    text = demo["all"]
    r0 = trial.runs[0]
    assert "Granovskii" in text and "Kudryavtsev" in text
    assert f"Variant {s.variant}" in text or f"Variant {s.variant}:" in text
    assert f"Confidence probability P {num(s.p)}" in text
    assert f"Dead-zone coefficient M {num(s.m)}" in text
    assert f"{num(s.effective().sigma_max)}°" in text
    assert f"{num(s.effective().sigma_ref_max)}°" in text
    assert f"K* = {num(r0.criterion6.k_star)}" in text
    assert f"K** = {num(r0.criterion6.k_star_star)}" in text
    assert f"{num(r0.criterion6.limit_star)}°" in text
    assert f"{num(r0.criterion5.limit_good)}°²" in text and f"{num(r0.criterion5.limit_bad)}°²" in text


def test_run_tables_equal_the_results(demo: dict[str, Any]) -> None:
    for r in demo["trial"].runs:
        text = run_section(demo, r.name)
        c5, c6, cl = r.criterion5, r.criterion6, r.confidence_limits
        # Each table's value row, in the order of its columns.
        moments = f"{count(r.n)} {num(r.mean)} {num(r.variance)} {num(r.std)} {num(r.sigma_ts)}"
        crit5 = f"{num(c5.variance)} {num(c5.limit_good)} {num(c5.limit_bad)} {c5.verdict.label}"
        crit6 = (
            f"{num(c6.center)} {num(c6.k_star)} {num(c6.limit_star)} {count(c6.n_plus)} "
            f"{num(c6.k_star_star)} {num(c6.limit_star_star)} {count(c6.n_plus_plus)} {num(c6.allowed)} "
            f"{c6.verdict.label}"
        )
        conf = f"{num(cl.center)} {num(cl.k)} {num(cl.sigma_ts)} {num(cl.low)} {num(cl.up)}"
        for row in (moments, crit5, crit6, conf):
            assert row in text, f"run {r.name}: row {row!r} not in the protocol"
        assert f"Verdict of {run_ref(r.name)}: {r.verdict.label}." in text


def test_numbers_parse_back_to_the_results(demo: dict[str, Any]) -> None:
    """Read the "All runs" table back with float() and compare within the printed precision."""
    trial = demo["trial"]
    page = next(t for t in demo["texts"] if "7 Results over the trial" in t)
    for r in trial.runs:
        m = re.search(
            rf"\b{re.escape(r.name)} (\d{{1,3}}(?: \d{{3}})*) (\S+) (\S+) (\S+) (\d+(?: \d{{3}})*) "
            r"(\d+(?: \d{3})*) (\S+) (GOOD|UNDECIDED|BAD) "
            r"(GOOD|UNDECIDED|BAD) (GOOD|UNDECIDED|BAD)",
            page,
        )
        assert m, f"row of {r.name} not found"
        n, mean, var, sig, n_plus, n_pp, allowed, v5, v6, v = m.groups()
        n, n_plus, n_pp = (int(v.replace(" ", "")) for v in (n, n_plus, n_pp))
        assert n == r.n and n_plus == r.criterion6.n_plus and n_pp == r.criterion6.n_plus_plus
        for parsed, value in (
            (mean, r.mean),
            (var, r.variance),
            (sig, r.sigma_ts),
            (allowed, r.criterion6.allowed),
        ):
            assert within_printed_precision(parse(parsed), value), (r.name, parsed, value)
        assert (v5, v6, v) == (r.criterion5.verdict.label, r.criterion6.verdict.label, r.verdict.label)
    w = trial.worst
    m = re.search(r"The paper's limits \(7\) over the trial \(plug-in values\) \[(\S+)°, (\S+)°\]", page)
    assert m
    assert within_printed_precision(parse(m.group(1)), w.low) and within_printed_precision(
        parse(m.group(2)), w.up
    )
    m = re.search(r"Largest \S+ ?x (\S+)°² \((?:run )?(\S+)\)", page)
    assert m and m.group(2) == w.variance_run and within_printed_precision(parse(m.group(1)), w.variance)


def test_each_input_sha256_is_in_its_run_section(demo: dict[str, Any]) -> None:
    project = demo["project"]
    for entry in project.runs:
        section = run_section(demo, entry.name)
        for f, h in zip(entry.files, entry.sha256, strict=True):
            assert f"SHA-256 {h}" in section, (entry.name, f)
            assert Path(f).name in section


def test_verdicts(demo: dict[str, Any]) -> None:
    trial = demo["trial"]
    # The demo is built to give one verdict of each kind (run4: a GOOD with a high risk).
    assert [r.verdict for r in trial.runs] == [Verdict.GOOD, Verdict.UNDECIDED, Verdict.BAD, Verdict.GOOD]
    for r in trial.runs:
        assert f"{run_head(r.name)} — {r.verdict.label}" in run_section(demo, r.name)
    text = demo["all"]
    assert text.count(f"Overall verdict: {trial.verdict.label}") == 2  # on page 1 and with the worst case
    assert "Overall verdict: BAD" in demo["texts"][0]
    assert f"Worst verdict {trial.worst.verdict.label} (run3)" in text  # never "run run3"


def test_software_version_and_settings_digest(demo: dict[str, Any]) -> None:
    trial = demo["trial"]
    text = demo["all"]
    assert f"{trial.software['name']} {trial.software['version']}" in text
    digest = trial.settings.digest()
    assert f"Settings SHA-256 {digest}" in text
    # Every page's footer names the settings digest too.
    assert all(f"settings SHA-256 {digest[:16]}" in t for t in demo["texts"])


def test_diagnostics_warnings_and_signatures(demo: dict[str, Any]) -> None:
    text = demo["all"]
    assert "4 Assumption checks (diagnostics)" in text and "5 Warnings" in text
    flowed = re.sub(r"-\s+", "-", text)  # a table cell may break "normal-uniform" at its hyphen
    for r in demo["trial"].runs:
        assert r.diagnostics is not None
        assert r.diagnostics.distributions[0].reading in flowed
    for role in ("Performed by", "Checked by", "Approved by"):
        assert role in text
    assert "B. Checker" in demo["texts"][-1]
    assert demo["texts"][-1].count("signature") == 3 and demo["texts"][-1].count("date") >= 3


def test_plots_are_vector_with_labelled_axes(demo: dict[str, Any]) -> None:
    reader = pypdf.PdfReader(demo["pdf"])
    for page in reader.pages:
        xobjects = (page.get("/Resources") or {}).get("/XObject") or {}
        images = [k for k, v in xobjects.items() if v.get_object().get("/Subtype") == "/Image"]
        assert not images, "plots must be drawn as vectors, not embedded images"
    for r in demo["trial"].runs:
        section = run_section(demo, r.name)
        assert "x = TS − RS (°)" in section  # series y axis and histogram x axis, with the unit
        assert "density (1/°)" in section
        assert "time from the run's first sample (min)" in section
    assert os.path.getsize(demo["pdf"]) < 1_000_000


def test_fonts_are_embedded(demo: dict[str, Any]) -> None:
    reader = pypdf.PdfReader(demo["pdf"])
    seen = set()
    for page in reader.pages:
        fonts = (page.get("/Resources") or {}).get("/Font") or {}
        for ref in fonts.values():
            font = ref.get_object()
            for desc_font in font.get("/DescendantFonts", [font]):
                d = desc_font.get_object().get("/FontDescriptor")
                assert d is not None
                d = d.get_object()
                assert any(k in d for k in ("/FontFile", "/FontFile2", "/FontFile3")), d.get("/FontName")
                seen.add(str(d.get("/FontName")))
    assert seen


def assert_text_inside_margins(pdf: Path) -> None:
    """Every text run starts inside the printable area (18/15 mm left/right, 12 mm top/bottom)."""
    reader = pypdf.PdfReader(pdf)
    for k, page in enumerate(reader.pages, start=1):
        width = float(page.mediabox.width)
        height = float(page.mediabox.height)
        xs: list[float] = []
        ys: list[float] = []

        def visit(
            text: str,
            cm: list[float],
            tm: list[float],
            font: Any,
            size: float,
            xs: list[float] = xs,
            ys: list[float] = ys,
        ) -> None:
            if text.strip():
                xs.append(tm[4] * cm[0] + tm[5] * cm[2] + cm[4])
                ys.append(tm[4] * cm[1] + tm[5] * cm[3] + cm[5])

        page.extract_text(visitor_text=visit)
        mm = 72 / 25.4
        assert min(xs) >= 17.5 * mm and max(xs) <= width - 15 * mm - 5, f"page {k}"
        assert min(ys) >= 11 * mm and max(ys) <= height - 11 * mm, f"page {k}"


def test_text_stays_inside_the_page_margins(demo: dict[str, Any]) -> None:
    """No table or paragraph runs off the page."""
    assert_text_inside_margins(demo["pdf"])


def test_long_paths_wrap_instead_of_running_off_the_page(qapp: Any, tmp_path: Path) -> None:
    trial = short_trial(1)
    long_path = "/data/" + "x" * 260 + "/leg01_with_an_unbreakable_name_" + "y" * 80 + ".csv"
    digest = "ab" * 32
    run = replace(trial.runs[0], source={"files": [{"path": long_path, "sha256": digest}]})
    trial = replace(trial, runs=(run,))
    out = write_protocol_pdf(tmp_path / "paths.pdf", trial, None, INFO)
    render_pngs(out, "paths")
    assert_text_inside_margins(out)
    assert f"SHA-256 {digest}" in " ".join(page_texts(out))


# -- other page sizes, other devices, pagination -------------------------------------------------------


def short_trial(n_runs: int, duration_s: float = 900.0) -> Any:
    settings = Settings.from_dict({**DEMO_SETTINGS, "trim_start": 60.0})
    runs = [
        simulate_run(RunSpec(f"leg{i + 1:02d}", duration_s=duration_s, rate_hz=2.0, seed=i))
        for i in range(n_runs)
    ]
    return analyze_trial(runs, settings)


def test_letter_page_size(qapp: Any, tmp_path: Path) -> None:
    trial = short_trial(2)
    out = write_protocol_pdf(tmp_path / "letter.pdf", trial, None, INFO, page_size="Letter")
    reader = pypdf.PdfReader(out)
    assert (round(float(reader.pages[0].mediabox.width)), round(float(reader.pages[0].mediabox.height))) == (
        612,
        792,
    )
    texts = [squash(p.extract_text()) for p in reader.pages]
    assert all(f"Page {i} of {len(texts)}" in t for i, t in enumerate(texts, start=1))
    with pytest.raises(ReportError, match="page size"):
        write_protocol_pdf(tmp_path / "x.pdf", trial, None, INFO, page_size="A3")


def test_long_remarks_flow_on_over_pages(qapp: Any, tmp_path: Path) -> None:
    """A remarks field of two pages starts on page 1 and continues, cut between lines, nothing lost."""
    trial = short_trial(2)
    meta = TrialMeta(title="Long trial " + "with a very long title " * 8, remarks="Remarks. " * 900)
    project = Project(meta=meta, settings=trial.settings)
    out = write_protocol_pdf(tmp_path / "long.pdf", trial, project, INFO)
    render_pngs(out, "long")
    texts = page_texts(out)
    n = len(texts)
    assert all(f"Page {i} of {n}" in t for i, t in enumerate(texts, start=1))
    assert "Remarks. Remarks." in texts[0]  # no page left empty in front of it
    assert " ".join(texts).count("Remarks.") == 900
    assert "Long trial with a very long title" in texts[-1]  # the header's title is elided, not dropped


def test_long_table_splits_between_rows_under_its_header(qapp: Any) -> None:
    """The layout engine itself: a 150-row table on A4 continues on further pages, header repeated."""
    from PySide6.QtCore import QBuffer, QIODevice
    from PySide6.QtGui import QPainter, QPdfWriter

    from heading_gui.report.layout import Context, Fonts, Frame, HtmlBlock, TableBlock, paginate, paint_pages
    from heading_gui.report.protocol import _page_layout

    buf = QBuffer()
    buf.open(QIODevice.OpenModeFlag.WriteOnly)
    writer = QPdfWriter(buf)
    writer.setResolution(1200)
    writer.setPageLayout(_page_layout("A4"))
    painter = QPainter(writer)
    ctx = Context(writer, painter, Fonts.choose())
    head = "<tr><th>Row</th><th>Value</th></tr>"
    rows = [f"<tr><td>row{i:03d}</td><td>{i * 0.5:g}</td></tr>" for i in range(150)]
    blocks = [
        HtmlBlock("<p>Intro " * 40 + "</p>"),
        TableBlock([head], rows, table_attrs='width="100%" border="1"', caption="<p><b>Big table</b></p>"),
    ]
    pages = paginate(ctx, blocks)
    for page in pages:
        for block, top in page.items:
            assert top + block.height(ctx) <= ctx.body_h + 1, "a block runs past the bottom of the page"
    paint_pages(ctx, pages, Frame("Header", "sub", "right", "footer", "footer right"))
    painter.end()
    texts = [
        squash(p.extract_text()) for p in pypdf.PdfReader(__import__("io").BytesIO(bytes(buf.data()))).pages
    ]
    assert len(texts) == len(pages) >= 3
    for t in texts:
        assert "Row Value" in t and "Big table" in t
    assert all("(continued)" in t for t in texts[1:])
    joined = " ".join(texts)
    assert all(joined.count(f"row{i:03d} ") == 1 for i in range(150))


def test_other_settings_units_exclusions(qapp: Any, tmp_path: Path) -> None:
    """Variant A, X·sec φ norms, arc minutes, a detrend and many excluded intervals."""
    d = {
        **DEMO_SETTINGS,
        "variant": "A",
        "units": "arcmin",
        "secant_norms": True,
        "latitude": 60.0,
        "detrend": "poly1",
        "trim_start": 30.0,
    }
    d["norms"] = {"sigma_max": 3.0, "sigma_ref_max": 4.8}
    settings = Settings.from_dict(d)
    run = simulate_run(RunSpec("legA", duration_s=1800.0, rate_hz=2.0, seed=5))
    excluded = tuple((100.0 + 60 * k, 110.0 + 60 * k) for k in range(20))
    trial = analyze_trial([replace(run, excluded=excluded)], settings)
    out = write_protocol_pdf(tmp_path / "a.pdf", trial, None, INFO)
    render_pngs(out, "variant-a")
    text = " ".join(page_texts(out))
    e = settings.effective()
    assert f"X·sec φ with X = {num(3.0)}′ and φ = 60°: {num(e.sigma_max)}′ (sec φ = {num(e.secant)})" in text
    assert "Centre c of the bands c = 0" in text
    r = trial.runs[0]
    assert f"{count(r.n)} {num(r.mean)} {num(r.variance)} {num(r.std)} {num(r.sigma_ts)}" in text
    assert "x = TS − RS (′)" in text and "density (1/′)" in text
    assert "20 intervals" in text and "Excluded intervals of run legA" in text
    for k in (0, 19):
        assert f"{fmt(100.0 + 60 * k, 6)}–{fmt(110.0 + 60 * k, 6)} s" in text
    assert "poly1 removed" in text


def test_render_refuses_other_threads(qapp: Any, tmp_path: Path) -> None:
    import threading

    trial = short_trial(1)
    errors: list[BaseException] = []

    def work() -> None:
        try:
            write_protocol_pdf(tmp_path / "t.pdf", trial, None, INFO)
        except BaseException as e:  # collected for the assertion below
            errors.append(e)

    t = threading.Thread(target=work)
    t.start()
    t.join(60)
    assert errors and isinstance(errors[0], ReportError) and "GUI thread" in str(errors[0])
    assert not (tmp_path / "t.pdf").exists()


def test_print_protocol_uses_the_same_layout(qapp: Any, tmp_path: Path) -> None:
    from PySide6.QtPrintSupport import QPrinter

    trial = short_trial(2)
    pdf = write_protocol_pdf(tmp_path / "a.pdf", trial, None, INFO)
    printer = QPrinter(QPrinter.PrinterMode.HighResolution)
    printer.setOutputFormat(QPrinter.OutputFormat.PdfFormat)
    printer.setOutputFileName(str(tmp_path / "printed.pdf"))
    setup_printer(printer, "A4")
    pages = print_protocol(printer, trial, None, INFO)
    printed = page_texts(tmp_path / "printed.pdf")
    assert pages == len(printed) == len(page_texts(pdf))
    r = trial.runs[0]
    assert f"{count(r.n)} {num(r.mean)} {num(r.variance)}" in " ".join(printed)


def test_print_preview_dialog_paints_the_protocol(qapp: Any) -> None:
    from PySide6.QtPrintSupport import QPrintPreviewWidget

    from heading_gui.report.protocol import make_print_preview

    trial = short_trial(2)
    dialog = make_print_preview(None, trial, None, INFO)
    try:
        dialog.show()
        qapp.processEvents()
        preview = dialog.findChild(QPrintPreviewWidget)
        preview.updatePreview()
        qapp.processEvents()
        assert dialog.protocol_error is None
        assert preview.pageCount() >= 4
    finally:
        dialog.close()
        dialog.deleteLater()


def test_peak_decimation_keeps_extremes_and_gaps() -> None:
    import numpy as np

    from heading_gui.report.plots import MAX_POINTS, peak_decimate

    rng = np.random.default_rng(1)
    t = np.arange(1_000_003, dtype=float) * 0.01
    x = rng.normal(size=t.size)
    x[123_457], x[765_431] = 9.0, -8.0  # outliers criterion (6) counts must show
    keep = (t < 3000.0) | (t > 4000.0)  # an excluded interval
    td, xd = peak_decimate(t[keep], x[keep])
    assert td.size <= MAX_POINTS + 8
    assert np.nanmax(xd) == 9.0 and np.nanmin(xd) == -8.0
    assert np.isnan(xd).sum() == 1  # the curve is broken at the gap, not drawn across it
    finite = td[np.isfinite(td)]
    assert np.all(np.diff(finite) >= 0) and not np.any((finite > 3000.0) & (finite < 4000.0))
    _, small_x = peak_decimate(t[:500], x[:500])
    assert np.array_equal(small_x, x[:500])  # short series are drawn as they are


def test_protocol_info_round_trip() -> None:
    info = ProtocolInfo.from_dict({**INFO.to_dict(), "unknown": "ignored", "approved_by": None})
    assert info == INFO


# -- writing: atomic, never over an input, clear errors -------------------------------------------------


def test_write_is_atomic_and_keeps_the_old_file_on_failure(
    qapp: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import heading_gui.report.protocol as protocol

    trial = short_trial(1)
    target = tmp_path / "p.pdf"
    target.write_bytes(b"old protocol")

    def boom(*args: Any, **kwargs: Any) -> Any:
        raise RuntimeError("renderer crashed")

    monkeypatch.setattr(protocol, "protocol_pdf_bytes", boom)
    with pytest.raises(RuntimeError):
        write_protocol_pdf(target, trial, None, INFO)
    assert target.read_bytes() == b"old protocol"
    monkeypatch.undo()
    write_protocol_pdf(target, trial, None, INFO)
    assert target.read_bytes().startswith(b"%PDF")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.pdf"]  # no temporary file left behind


def test_refuses_to_overwrite_inputs(qapp: Any, demo_copy: Path) -> None:
    project = load_project(demo_copy)
    trial = analyze_trial(demo_trial_runs(project), project.settings)
    for victim in (demo_copy, demo_copy.parent / "run1.csv", demo_copy.parent / "." / "run2.csv"):
        before = victim.read_bytes()
        with pytest.raises(ReportError, match="refusing to overwrite an input"):
            write_protocol_pdf(victim, trial, project, INFO)
        assert victim.read_bytes() == before


def test_unwritable_targets(qapp: Any, tmp_path: Path) -> None:
    trial = short_trial(1)
    with pytest.raises(ReportError, match="is a folder"):
        write_protocol_pdf(tmp_path, trial, None, INFO)
    with pytest.raises(ReportError, match="does not exist"):
        write_protocol_pdf(tmp_path / "missing" / "p.pdf", trial, None, INFO)


# -- the command line ------------------------------------------------------------------------------------


def test_cli_report_in_process(
    qapp: Any, demo_copy: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from heading_gui.cli import main

    out = tmp_path / "out" / "protocol.pdf"
    out.parent.mkdir()
    out.write_bytes(b"previous version")
    rc = main(
        [
            "report",
            str(demo_copy),
            "-o",
            str(out),
            "--protocol-number",
            "CLI-7",
            "--operator",
            "C. Li",
            "--page-size",
            "Letter",
        ]
    )
    assert rc == 0, capsys.readouterr().err
    assert "BAD" in capsys.readouterr().out
    assert out.read_bytes().startswith(b"%PDF")
    texts = page_texts(out)
    assert all(f"Page {i} of {len(texts)}" in t for i, t in enumerate(texts, start=1))
    assert "Test protocol No. CLI-7" in texts[0] and "C. Li" in texts[0]
    assert sorted(p.name for p in out.parent.iterdir()) == ["protocol.pdf"]


def test_cli_errors_in_process(
    qapp: Any, demo_copy: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from heading_gui.cli import main

    before = (demo_copy.parent / "run3.csv").read_bytes()
    rc = main(["report", str(tmp_path / "missing.hgtrial"), "-o", str(tmp_path / "p.pdf")])
    err = capsys.readouterr().err
    assert rc == 2 and "missing.hgtrial" in err and not (tmp_path / "p.pdf").exists()
    cases = [
        (tmp_path, "is a folder"),
        (tmp_path / "nowhere" / "p.pdf", "does not exist"),
        (demo_copy.parent / "run3.csv", "refusing to overwrite an input"),
        (demo_copy, "refusing to overwrite an input"),
    ]
    for target, message in cases:
        rc = main(["report", str(demo_copy), "-o", str(target)])
        err = capsys.readouterr().err
        assert rc == 2, target
        assert err.startswith("heading-gui: error: ") and message in err and err.count("\n") == 1, err
    assert (demo_copy.parent / "run3.csv").read_bytes() == before


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "QT_QPA_PLATFORM": "offscreen"}
    env.pop("DISPLAY", None)
    return subprocess.run(
        [sys.executable, "-m", "heading_gui", "report", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        env=env,
        timeout=300,
    )


def test_cli_subprocess_unwritable_target(demo_copy: Path, tmp_path: Path) -> None:
    proc = _cli(str(demo_copy), "-o", str(tmp_path / "no such folder" / "p.pdf"), cwd=tmp_path)
    assert proc.returncode == 2
    assert "does not exist" in proc.stderr and "Traceback" not in proc.stderr


def test_cli_subprocess_writes_a_pdf(demo_copy: Path, tmp_path: Path) -> None:
    out = tmp_path / "sub.pdf"
    proc = _cli(str(demo_copy), "-o", str(out), "--protocol-number", "SUB-1", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    texts = page_texts(out)
    assert "Test protocol No. SUB-1" in texts[0]
    assert all(f"Page {i} of {len(texts)}" in t for i, t in enumerate(texts, start=1))
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


# -- runs left out, runs that cannot be used (issue 15) -----------------------------------------------


def _left_out_copy(demo_copy: Path, reason: str) -> Path:
    project = load_project(demo_copy)
    project.runs[1].include = False
    project.runs[1].left_out_reason = reason
    project.save()
    return demo_copy


def test_runs_left_out_are_on_page_1_with_their_reason(qapp: Any, demo_copy: Path, tmp_path: Path) -> None:
    project = load_project(_left_out_copy(demo_copy, "RS lost its fix <for 20 min>"))
    runs = [lr.run for lr in project.load_runs()]
    assert [r.name for r in runs] == ["run1", "run3", "run4"]
    trial = analyze_trial(runs, project.settings)
    out = write_protocol_pdf(tmp_path / "left-out.pdf", trial, project, INFO)
    render_pngs(out, "left-out")
    texts = page_texts(out)
    assert f"Overall verdict: {trial.verdict.label}" in texts[0]
    assert "The trial's verdict covers 3 of 4 runs." in texts[0]
    # Escaped, never markup: the reason comes from the project file.
    assert "Left out by the user: run2 (reason: RS lost its fix <for 20 min>)." in texts[0]
    assert "Runs 3 of 4 (1 left out by the user" in texts[0]
    assert all("overall verdict BAD (3 of 4 runs)" in t for t in texts)  # every page's footer
    assert "3 of 4 runs analysed (1 left out by the user: run2)" in texts[-1]
    assert "Runs of the project not included" not in " ".join(texts)


def test_all_runs_covered_says_nothing_more(demo: dict[str, Any]) -> None:
    assert "covers" not in demo["texts"][0] and "Left out by the user" not in demo["all"]
    assert "Runs 4 " in demo["texts"][0]


def test_a_result_without_an_included_run_is_refused(qapp: Any, demo_copy: Path, tmp_path: Path) -> None:
    """The window's old defect: run2 could not be loaded, the result held run1 and run3 only, and the
    protocol printed the verdict of two runs as the trial's without a word."""
    project = load_project(demo_copy)
    runs = [project.load_run(e).run for e in project.runs if e.name != "run2"]
    trial = analyze_trial(runs, project.settings)
    with pytest.raises(ReportError, match=r"the trial includes run2, but the results do not") as info:
        write_protocol_pdf(tmp_path / "p.pdf", trial, project, INFO)
    assert "re-link" in str(info.value) and "leave the run out" in str(info.value)
    assert not (tmp_path / "p.pdf").exists()
    # The other way round: results that still hold a run the trial now leaves out.
    full = analyze_trial([lr.run for lr in project.load_runs()], project.settings)
    project.runs[1].include = False
    with pytest.raises(ReportError, match=r"the results include run2, which the trial leaves out"):
        write_protocol_pdf(tmp_path / "p.pdf", full, project, INFO)


def test_cli_report_lists_runs_left_out_and_refuses_unusable_ones(
    qapp: Any, demo_copy: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from heading_gui.cli import main

    # An included run whose input changed: refused, naming the run (the protocol is never partial).
    with open(demo_copy.parent / "run2.csv", "a", encoding="utf-8") as fh:
        fh.write("3600.00,10.00000,10.00000\n")
    rc = main(["report", str(demo_copy), "-o", str(tmp_path / "p.pdf")])
    err = capsys.readouterr().err
    assert rc == 2 and "run2" in err and "changed since it was added" in err
    assert not (tmp_path / "p.pdf").exists()
    # Left out with a reason: written, and said on stdout and on page 1.
    _left_out_copy(demo_copy, "input edited after the trial")
    rc = main(["report", str(demo_copy), "-o", str(tmp_path / "p.pdf")])
    out = capsys.readouterr().out
    assert rc == 0
    assert "3 of 4 runs" in out and "left out by the user: run2 (reason: input edited after the trial)" in out
    assert (
        "Left out by the user: run2 (reason: input edited after the trial)."
        in page_texts(tmp_path / "p.pdf")[0]
    )


def test_cli_analyze_json_lists_runs_left_out(demo_copy: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import json

    from heading_gui.cli import main

    rc = main(["analyze", str(demo_copy), "--json", "-"])
    blob = json.loads(capsys.readouterr().out)
    assert rc == 0 and blob["left_out"] == [] and len(blob["runs"]) == 4
    _left_out_copy(demo_copy, "not part of the acceptance")
    rc = main(["analyze", str(demo_copy), "--json", "-"])
    captured = capsys.readouterr()
    blob = json.loads(captured.out)
    assert rc == 0
    assert blob["left_out"] == [{"name": "run2", "reason": "not part of the acceptance"}]
    assert [r["name"] for r in blob["runs"]] == ["run1", "run3", "run4"]
    assert "left out by the user (not in the verdict): run2 (not part of the acceptance)" in captured.err
